# tests for perception/: synthetic images and depth with known answers.
fiore_add_gtest(fiore_tests_perception
  LABELS unit perception
  SOURCES
    test_color.cpp
    test_segmentation.cpp
    test_localization.cpp
    test_pipeline.cpp
  LIBS fiore::perception)
