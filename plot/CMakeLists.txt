# plot/: the paper's figures from plain run data, drawn with OpenCV.
add_library(encircle_plot STATIC figures.cpp)
target_include_directories(encircle_plot PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(encircle_plot PUBLIC encircle_core opencv_core opencv_imgproc)
