// Paths of the test data exported by scripts/make_test_bundles.sh (the CTest fixture
// `export_test_bundles`), and a scratch-directory helper for tests that corrupt copies.
#pragma once

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <unistd.h>

namespace seam::testing {

inline std::string TestDataPath(const std::string& name) { return std::string(SEAM_TEST_DATA_DIR) + "/" + name; }

// A fresh copy of a test bundle in a per-test temporary directory, removed on destruction.
class ScratchBundle {
 public:
  explicit ScratchBundle(const std::string& source_name, const std::string& tag) {
    dir_ = std::filesystem::temp_directory_path() / ("seam_test_" + tag + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir_);
    std::filesystem::copy(TestDataPath(source_name), dir_, std::filesystem::copy_options::recursive);
  }
  ~ScratchBundle() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  std::string path() const { return dir_.string(); }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

  std::string Read(const std::string& name) const {
    std::ifstream in(file(name), std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  void Write(const std::string& name, const std::string& content) const {
    std::ofstream out(file(name), std::ios::binary | std::ios::trunc);
    out << content;
  }

 private:
  std::filesystem::path dir_;
};

}  // namespace seam::testing
