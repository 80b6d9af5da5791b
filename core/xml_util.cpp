#include "core/xml_util.hpp"

namespace fiore::detail {

void failAt(ErrorCode code, const std::string& source, const std::string& element,
            const std::string& reason, const tinyxml2::XMLElement* at) {
  std::string r = reason;
  if (at != nullptr && at->GetLineNum() > 0)
    r += " (line " + std::to_string(at->GetLineNum()) + ")";
  throw Error(code, source, element, r);
}

const tinyxml2::XMLElement* parseRobotDocument(tinyxml2::XMLDocument& doc, const std::string& xml,
                                               const std::string& source) {
  if (doc.Parse(xml.c_str(), xml.size()) != tinyxml2::XML_SUCCESS) {
    throw Error(ErrorCode::kParseError, source, "line " + std::to_string(doc.ErrorLineNum()),
                std::string("malformed XML: ") + doc.ErrorStr());
  }
  const tinyxml2::XMLElement* robot = doc.RootElement();
  if (robot == nullptr || std::string(robot->Name()) != "robot") {
    failAt(
        ErrorCode::kInvalidModel, source, "robot",
        std::string("the root element is <") + (robot ? robot->Name() : "") + ">, expected <robot>",
        robot);
  }
  return robot;
}

}  // namespace fiore::detail
