#pragma once
// Helpers shared by the core tests.

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <string>

#include "core/error.hpp"

namespace fiore::test {

inline std::string dataDir() {
  return FIORE_TEST_DATA_DIR;
}

// Runs fn, expects a fiore::Error with `code` whose what() contains every fragment.
inline ::testing::AssertionResult throwsError(const std::function<void()>& fn, ErrorCode code,
                                              std::initializer_list<std::string> fragments) {
  try {
    fn();
  } catch (const Error& e) {
    if (e.code() != code) {
      return ::testing::AssertionFailure() << "code " << toString(e.code()) << ", expected "
                                           << toString(code) << "; what(): " << e.what();
    }
    for (const auto& f : fragments) {
      if (std::string(e.what()).find(f) == std::string::npos) {
        return ::testing::AssertionFailure() << "what() lacks \"" << f << "\": " << e.what();
      }
    }
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "non-fiore exception: " << e.what();
  }
  return ::testing::AssertionFailure() << "no exception";
}

// A fresh directory per test, removed at the end.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("fiore_core_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
             std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  std::string write(const std::string& name, const std::string& content) const {
    const auto p = path_ / name;
    std::filesystem::create_directories(p.parent_path());
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
  }
  std::string str() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace fiore::test
