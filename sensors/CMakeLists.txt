# sensors/: everything that turns the world into Frames: the simulator and scenario files, TUM trajectories,
# measured range noise, rigs (UDP pose streams, ArUco cameras) and the rig as one range source with its output.
add_library(encircle_sensors STATIC scenario.cpp simulator.cpp tum.cpp range_noise.cpp pose_stream.cpp rig.cpp
  camera_source.cpp marker_edges.cpp rig_source.cpp scene_render.cpp camera_sensor.cpp)
target_link_libraries(encircle_sensors PUBLIC encircle_core encircle_json encircle_net encircle_uplink Threads::Threads
  opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio opencv_calib3d opencv_aruco)
