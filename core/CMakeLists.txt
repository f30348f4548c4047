# core/: pure math on Eigen. No Boost, OpenCV, JSON, files, clocks or threads here.
add_library(encircle_core STATIC
  gains.cpp fwnn.cpp center_rls.cpp paper_estimator.cpp kalman_estimator.cpp imm_estimator.cpp estimator_factory.cpp closed_loop.cpp radius.cpp clearance_guard.cpp range_screen.cpp target_tracks.cpp target_images.cpp encirclement_loop.cpp)
target_include_directories(encircle_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(encircle_core PUBLIC Eigen3::Eigen)
