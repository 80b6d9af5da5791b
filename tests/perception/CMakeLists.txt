# tests for perception/: synthetic images and depth with known answers.
fiore_add_gtest(fiore_tests_perception
  LABELS unit perception
  SOURCES
    test_color.cpp
    test_segmentation.cpp
    test_localization.cpp
    test_pipeline.cpp
    test_peduncle.cpp
  LIBS fiore::perception)

# The evaluation harness' scoring (apps/perception_eval): pure, no rendering.
fiore_add_gtest(fiore_tests_perception_eval
  LABELS unit perception
  SOURCES test_eval_scoring.cpp
  LIBS fiore::apps_perception_eval)

# Scenario: the whole evaluation on 8 rendered views prints the thesis-vs-fiore table.
add_test(NAME perception.eval_scenario
  COMMAND bash -c "out=$($<TARGET_FILE:fiore> perception eval --views 8 --out ${CMAKE_CURRENT_BINARY_DIR}/eval_scratch) && echo \"$out\" && echo \"$out\" | grep -q '^all  *fiore' && echo \"$out\" | grep -q '^all  *thesis'")
set_tests_properties(perception.eval_scenario PROPERTIES LABELS "scenario;perception" TIMEOUT 180)
