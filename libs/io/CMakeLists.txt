mvgsr_add_library(io
  DEPS mvgsr::scene opencv_core opencv_imgproc
  PRIVATE_DEPS opencv_imgcodecs opencv_calib3d ZLIB::ZLIB TinyGLTF::TinyGLTF)
target_include_directories(mvgsr_io PUBLIC ${OpenCV_INCLUDE_DIRS})
