# tests for perception/: synthetic images and depth with known answers.
fiore_add_gtest(fiore_tests_perception
  LABELS unit perception
  SOURCES
    test_color.cpp
    test_segmentation.cpp
    test_localization.cpp
    test_pipeline.cpp
    test_peduncle.cpp
    test_depth_split.cpp
    test_touching_centre.cpp
    test_roi_determinism.cpp
    test_fruit.cpp
    test_merge.cpp
    test_female_chroma.cpp
  LIBS fiore::perception)

# The evaluation harness' scoring (apps/perception_eval): pure, no rendering.
fiore_add_gtest(fiore_tests_perception_eval
  LABELS unit perception
  SOURCES test_eval_scoring.cpp
  LIBS fiore::apps_perception_eval)

# Scenario: the whole evaluation on 8 rendered views prints the thesis-vs-fiore table, and the
# fiore row meets regression floors against ground truth (measured: precision 0.905, recall
# 1.0, F1 0.95, cut p95 1.3 mm; before the depth split / peduncle ownership / border fixes
# recall fell to ~0.85 and cut p95 to 50-100 mm).
add_test(NAME perception.eval_scenario
  COMMAND bash -c "out=$($<TARGET_FILE:fiore> perception eval --views 8 --out ${CMAKE_CURRENT_BINARY_DIR}/eval_scratch) && echo \"$out\" && echo \"$out\" | grep -q '^all  *thesis' && echo \"$out\" | awk '$1==\"all\" && $2==\"fiore\" {f=1; ok=($8>=0.8 && $9>=0.9 && $10>=0.88 && $17<=8)} END {exit !(f && ok)}'")
set_tests_properties(perception.eval_scenario PROPERTIES LABELS "scenario;perception" TIMEOUT 180)
