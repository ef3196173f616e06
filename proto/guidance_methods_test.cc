#include "proto/guidance_methods.h"

#include <set>

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(GuidanceMethodsTest, EveryWireValueHasOneNameAndBack) {
  std::set<std::string_view> names;
  std::set<int> values;
  for (const GuidanceMethodInfo& m : kGuidanceMethods) {
    EXPECT_TRUE(names.insert(m.name).second) << m.name;
    EXPECT_EQ(FindGuidanceMethod(m.name), &m);
    if (m.client_side) {
      EXPECT_EQ(m.method, seam::v1::GUIDANCE_METHOD_UNSPECIFIED) << m.name;
      EXPECT_EQ(FindServerGuidanceMethod(m.name), nullptr) << m.name;
      continue;
    }
    EXPECT_TRUE(values.insert(m.method).second) << m.name;
    EXPECT_EQ(FindGuidanceMethod(m.method), &m);
    EXPECT_EQ(FindServerGuidanceMethod(m.name), &m);
  }
  // Every value of the wire enum but UNSPECIFIED is in the table.
  const google::protobuf::EnumDescriptor* wire = seam::v1::GuidanceMethod_descriptor();
  for (int i = 0; i < wire->value_count(); ++i) {
    const int value = wire->value(i)->number();
    if (value == seam::v1::GUIDANCE_METHOD_UNSPECIFIED) continue;
    EXPECT_EQ(values.count(value), 1u) << wire->value(i)->name();
  }
  EXPECT_EQ(values.size(), static_cast<size_t>(wire->value_count() - 1));
}

TEST(GuidanceMethodsTest, NamesCostsAndUnknowns) {
  EXPECT_EQ(GuidanceMethodNameOr(seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN, "?"), "rtc-nojac");
  EXPECT_EQ(GuidanceMethodNameOr(seam::v1::GUIDANCE_METHOD_UNSPECIFIED, "default"), "default");
  EXPECT_EQ(GuidanceMethodNameOr(static_cast<seam::v1::GuidanceMethod>(99), "?"), "?");
  EXPECT_EQ(FindGuidanceMethod("none"), nullptr);
  EXPECT_TRUE(FindGuidanceMethod("rtc")->backward_pass);
  EXPECT_FALSE(FindGuidanceMethod("rtc-nojac")->backward_pass);
  EXPECT_TRUE(FindGuidanceMethod("seam-paper")->needs_tail);
  EXPECT_FALSE(FindGuidanceMethod("baseline")->needs_tail);
  EXPECT_EQ(JoinedGuidanceMethodNames(), "baseline, seam, seam-paper, rtc, rtc-nojac, bid");
  EXPECT_EQ(JoinedGuidanceMethodNames(",", /*with_client_side=*/true),
            "baseline,seam,seam-paper,rtc,rtc-nojac,bid,act-te");
}

}  // namespace
}  // namespace seam
