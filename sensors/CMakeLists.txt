# sensors/: everything that turns the world into Frames (simulator, scenario files).
add_library(encircle_sensors STATIC json_read.cpp scenario.cpp simulator.cpp tum.cpp range_noise.cpp pose_stream.cpp rig.cpp camera_source.cpp marker_edges.cpp)
target_link_libraries(encircle_sensors PUBLIC encircle_core nlohmann_json::nlohmann_json Threads::Threads
  opencv_core opencv_imgproc opencv_videoio opencv_calib3d opencv_aruco)
