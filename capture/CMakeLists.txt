file(GLOB_RECURSE capture_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(tomofluid_capture ${capture_sources})
add_library(tomofluid::capture ALIAS tomofluid_capture)
target_include_directories(tomofluid_capture
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(tomofluid_capture
  PUBLIC yaml-cpp ${OpenCV_LIBS}
  PRIVATE tomofluid::base spdlog::spdlog fmt::fmt)
if(TOMOFLUID_WITH_ARAVIS)
  target_link_libraries(tomofluid_capture PRIVATE PkgConfig::aravis)
  target_compile_definitions(tomofluid_capture PUBLIC TOMOFLUID_WITH_ARAVIS=1)
endif()
if(TOMOFLUID_WITH_V4L2)
  target_link_libraries(tomofluid_capture PRIVATE PkgConfig::libv4l2)
  target_compile_definitions(tomofluid_capture PUBLIC TOMOFLUID_WITH_V4L2=1)
endif()
# Replay of video files (cv::VideoCapture). Asked for here rather than in
# cmake/Dependencies.cmake to keep the change inside the capture module; this find_package
# resets OpenCV_LIBS in this folder's scope, which is why it comes after the link above.
# PUBLIC because the capture tests write their test videos with cv::VideoWriter.
find_package(OpenCV REQUIRED COMPONENTS videoio)
target_link_libraries(tomofluid_capture PUBLIC opencv_videoio)
