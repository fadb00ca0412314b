// `drapelab demo`: bad options and scenes are refused before the pipeline runs (DESIGN.md CLI
// contract: exit 2 naming what is wrong, nothing written).
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "testing/test_utils.h"

namespace drapelab {
namespace {

namespace fs = std::filesystem;

// Each of these used to be found only after the first specimen had been rendered, captured,
// measured and mapped (a minute), leaving its products in the output folder; a missing --scene
// left an empty output folder.
TEST(DemoCli, BadOptionsAndScenesAreRefusedBeforeTheWork) {
  const fs::path dir = testing::TempDir();
  const struct {
    std::string args, message;
  } cases[] = {
      {"--second-scene " + (dir / "nope.json").string(), "nope.json: cannot open scene file"},
      {"--params shear,wibble", "unknown material parameter 'wibble'"},
      {"--start-factor nan", "--start-factor: expected a finite factor > 0"},
      {"--scene " + (dir / "missing.json").string(), "missing.json: cannot open scene file"},
      // Taken as 2⁶⁴ − 1 before.
      {"--seed -1", "--seed: expected a whole number from 0 to 18446744073709551615, got '-1'"},
  };
  for (const auto& c : cases) {
    const auto r = testing::RunDrapelab("demo --out " + (dir / "out").string() + " " + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << ": " << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << ": " << r.output;
    EXPECT_FALSE(fs::exists(dir / "out")) << c.args;
  }
}

}  // namespace
}  // namespace drapelab
