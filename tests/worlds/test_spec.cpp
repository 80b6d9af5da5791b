// Spec parsing: every class of validation error names the JSON path and uses kInvalidSpec.
#include <gtest/gtest.h>

#include <functional>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "worlds/spec.hpp"

namespace fiore::worlds {
namespace {

using nlohmann::json;

json defaultJson() {
  return json::parse(defaultSpecText());
}

// Parses `j` and expects kInvalidSpec whose message contains every fragment.
void expectSpecError(const json& j, const std::vector<std::string>& fragments) {
  try {
    parseSpecText(j.dump(), "test.json");
    FAIL() << "no error for " << j.dump();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidSpec) << e.what();
    for (const auto& f : fragments)
      EXPECT_NE(std::string(e.what()).find(f), std::string::npos)
          << "message '" << e.what() << "' lacks '" << f << "'";
    EXPECT_EQ(std::string(e.what()).rfind("test.json: ", 0), 0u) << e.what();
  }
}

TEST(WorldSpec, DefaultParses) {
  const GreenhouseSpec s = defaultSpec();
  EXPECT_EQ(s.name, "default_greenhouse");
  EXPECT_EQ(s.beds.count, 4);
  EXPECT_EQ(s.beds.plantsPerBed, 10);
  EXPECT_DOUBLE_EQ(s.beds.aisleWidth, 2.0);
  EXPECT_DOUBLE_EQ(s.beds.tubHeight, 0.30);
  EXPECT_LE(s.plants.height.max, 1.2);
  EXPECT_EQ(s.lighting.mode, LightingMode::kFlash);
}

TEST(WorldSpec, NormalizedJsonRoundTrips) {
  const GreenhouseSpec s = defaultSpec();
  const std::string a = specToJson(s);
  const std::string b = specToJson(parseSpecText(a, "roundtrip"));
  EXPECT_EQ(a, b);
}

TEST(WorldSpec, MinimalSpecGetsDefaults) {
  const GreenhouseSpec s =
      parseSpecText(R"({"name": "tiny", "beds": {"count": 1, "plantsPerBed": 2}})", "t");
  EXPECT_EQ(s.seed, 1u);
  EXPECT_EQ(s.beds.segments, 1);
  EXPECT_DOUBLE_EQ(s.walls.sideMargin, s.beds.aisleWidth);  // follows the aisle width
}

TEST(WorldSpec, LengthGivesPlantCount) {
  const GreenhouseSpec s = parseSpecText(
      R"({"name": "l", "beds": {"count": 2, "length": 5.0, "plantSpacing": 0.5, "endMargin": 0.25}})",
      "t");
  EXPECT_EQ(s.beds.plantsPerBed, 10);
}

TEST(WorldSpec, OutOfRangeNamesPathAndValue) {
  json j = defaultJson();
  j["beds"]["count"] = 0;
  expectSpecError(j, {"beds.count: must be an integer in [1, 50], got 0"});
  j = defaultJson();
  j["flowers"]["touchingFraction"] = 1.5;
  expectSpecError(j, {"flowers.touchingFraction", "[0, 1]", "1.5"});
  j = defaultJson();
  j["plants"]["height"] = {1.0, 1.4};
  expectSpecError(j, {"plants.height[1]", "1.2"});
  j = defaultJson();
  j["obstacles"] = json::array({{{"center", {3.0, 1.0}}, {"size", {0.5, -1.0, 0.5}}}});
  expectSpecError(j, {"obstacles[0].size[1]"});
}

TEST(WorldSpec, WrongTypeNamesPathAndKind) {
  json j = defaultJson();
  j["beds"]["count"] = "four";
  expectSpecError(j, {"beds.count", "integer", "\"four\" (string)"});
  j = defaultJson();
  j["beds"]["count"] = 2.5;
  expectSpecError(j, {"beds.count", "2.5"});
  j = defaultJson();
  j["catwalks"]["enabled"] = 1;
  expectSpecError(j, {"catwalks.enabled", "true or false"});
  j = defaultJson();
  j["plants"] = 3;
  expectSpecError(j, {"plants: must be an object"});
  j = defaultJson();
  j["flowers"]["band"] = 0.5;
  expectSpecError(j, {"flowers.band", "[min, max]"});
  j = defaultJson();
  j["seed"] = -3;
  expectSpecError(j, {"seed", "integer"});
  j = defaultJson();
  j["obstacles"] = json::object();
  expectSpecError(j, {"obstacles: must be an array"});
}

TEST(WorldSpec, UnknownKeySuggestsNearest) {
  json j = defaultJson();
  j["beds"]["cuont"] = 4;
  expectSpecError(j, {"beds.cuont", "unknown key", "did you mean 'count'?"});
  j = defaultJson();
  j["flowers"]["mix"]["femal"] = 0.1;
  expectSpecError(j, {"flowers.mix.femal", "did you mean 'female'?"});
  j = defaultJson();
  j["lightning"] = json::object();
  expectSpecError(j, {"lightning", "did you mean 'lighting'?"});
  j = defaultJson();
  j["zzzzzzzzzz"] = 1;
  expectSpecError(j, {"zzzzzzzzzz: unknown key (known keys:"});
}

TEST(WorldSpec, MissingRequiredNamesPath) {
  json j = defaultJson();
  j.erase("name");
  expectSpecError(j, {"name: is required"});
  j = defaultJson();
  j["beds"].erase("count");
  expectSpecError(j, {"beds.count: is required"});
  j = defaultJson();
  j["beds"].erase("plantsPerBed");
  expectSpecError(j, {"beds.plantsPerBed: is required"});
  j = defaultJson();
  j.erase("beds");
  expectSpecError(j, {"beds: is required"});
  j = defaultJson();
  j["obstacles"] = json::array({{{"size", {0.5, 0.5, 0.5}}}});
  expectSpecError(j, {"obstacles[0].center: is required"});
}

TEST(WorldSpec, CrossFieldRules) {
  json j = defaultJson();
  j["beds"]["length"] = 5.0;
  expectSpecError(j, {"beds.length", "not both"});
  j = defaultJson();
  j["catwalks"]["width"] = 2.5;
  expectSpecError(j, {"catwalks.width", "beds.aisleWidth"});
  j = defaultJson();
  j["flowers"]["band"] = {0.2, 1.0};
  expectSpecError(j, {"flowers.band[0]", "tubHeight"});
  j = defaultJson();
  j["flowers"]["cutFromFlower"] = 0.09;
  expectSpecError(j, {"flowers.cutFromFlower", "peduncleLength"});
  j = defaultJson();
  j["plants"]["height"] = {1.2, 1.0};
  expectSpecError(j, {"plants.height", "exceeds max"});
  j = defaultJson();
  j["flowers"]["mix"] = {{"maleOpen", 0}, {"maleClosed", 0}, {"female", 0}};
  expectSpecError(j, {"flowers.mix", "not all be zero"});
  j = defaultJson();
  j["dock"]["aisle"] = 5;
  expectSpecError(j, {"dock.aisle", "[0, 4]"});
  j = defaultJson();
  j["beds"]["count"] = 50;
  j["beds"]["segments"] = 20;
  expectSpecError(j, {"beds.plantsPerBed", "at most 5000"});
  j = defaultJson();
  j["lighting"]["mode"] = "night";
  expectSpecError(j, {"lighting.mode", "\"night\""});
  j = defaultJson();
  j["name"] = "bad name!";
  expectSpecError(j, {"name", "[A-Za-z0-9_-]"});
  j = defaultJson();
  j["obstacles"] = json::array({{{"name", "c"}, {"center", {1, 1}}, {"size", {1, 1, 1}}},
                                {{"name", "c"}, {"center", {2, 1}}, {"size", {1, 1, 1}}}});
  expectSpecError(j, {"obstacles[1].name", "duplicate"});
}

TEST(WorldSpec, MalformedJsonIsParseError) {
  try {
    parseSpecText("{\"name\": ", "broken.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kParseError);
    EXPECT_NE(std::string(e.what()).find("broken.json"), std::string::npos);
  }
}

TEST(WorldSpec, MissingFileIsFileNotFound) {
  try {
    parseSpecFile("/nonexistent/spec.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kFileNotFound);
  }
}

}  // namespace
}  // namespace fiore::worlds
