// HOG: sizes, invariants that follow from the definition, the mirror
// permutation, padding, and filter responses against a direct sum.
#include "percept/recognition2d/hog.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace percept::recognition2d {
namespace {

Image RandomImage(int w, int h, int channels, unsigned seed) {
  Image im;
  im.width = w;
  im.height = h;
  im.channels = channels;
  im.data.resize(static_cast<size_t>(w) * h * channels);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 255.f);
  for (float& v : im.data) v = u(rng);
  return im;
}

TEST(Hog, SizeIsRoundedCellsLessTheBorder) {
  EXPECT_EQ(ComputeHog(RandomImage(64, 48, 1, 1), 8).width, 6);
  EXPECT_EQ(ComputeHog(RandomImage(64, 48, 1, 1), 8).height, 4);
  const FeatureMap f = ComputeHog(RandomImage(100, 77, 3, 2), 8);  // round(12.5)=13 (half away), round(9.6)=10
  EXPECT_EQ(f.width, 11);
  EXPECT_EQ(f.height, 8);
  EXPECT_TRUE(ComputeHog(RandomImage(16, 16, 1, 3), 8).empty());
}

TEST(Hog, FlatImageHasNoGradientFeatures) {
  Image im = RandomImage(48, 48, 1, 4);
  std::fill(im.data.begin(), im.data.end(), 100.f);
  const FeatureMap f = ComputeHog(im, 8);
  for (float v : f.data) EXPECT_EQ(v, 0.f);
}

TEST(Hog, FeaturesAreBoundedAndInvariantToContrastScale) {
  const Image im = RandomImage(80, 64, 3, 5);
  Image bright = im;
  for (float& v : bright.data) v *= 3.f;
  const FeatureMap a = ComputeHog(im, 8);
  const FeatureMap b = ComputeHog(bright, 8);
  ASSERT_EQ(a.data.size(), b.data.size());
  for (size_t i = 0; i < a.data.size(); ++i) {
    // Each bin averages four values clipped at 0.2 (times 0.5): at most 0.4;
    // a texture feature sums 18 clipped values times 0.2357.
    EXPECT_GE(a.data[i], 0.f);
    const int d = static_cast<int>(i % kHogDims);
    EXPECT_LE(a.data[i], (d < kHogTexture ? 0.4f : 0.2357f * 18 * 0.2f) + 1e-6f);
    // Block normalisation removes a global gain (eps aside).
    EXPECT_NEAR(a.data[i], b.data[i], 2e-3f);
  }
}

TEST(Hog, VerticalEdgeFillsTheHorizontalGradientBins) {
  // Left half dark, right half bright: gradient along +x, i.e. signed bin 0,
  // and unsigned bin 0.
  Image im = RandomImage(64, 64, 1, 6);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) im.at(x, y, 0) = x < 32 ? 10.f : 200.f;
  const FeatureMap f = ComputeHog(im, 8);
  const float* c = f.cell(2, 3);  // hist cell 3: pixels 24..31 hold the edge at 31/32
  int best = 0;
  for (int d = 0; d < 18; ++d) if (c[d] > c[best]) best = d;
  EXPECT_EQ(best, 0);
  EXPECT_GT(c[kHogUnsigned + 0], 0.1f);
  // Mirrored, the edge goes bright-to-dark: signed bin 9, same unsigned bin.
  Image mirrored = im;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) mirrored.at(x, y, 0) = im.at(63 - x, y, 0);
  const float* m = ComputeHog(mirrored, 8).cell(f.width - 1 - 2, 3);
  EXPECT_NEAR(m[9], c[0], 1e-5f);
  EXPECT_NEAR(m[kHogUnsigned], c[kHogUnsigned], 1e-5f);
}

TEST(Hog, FlipHogEqualsTheHogOfTheMirroredImage) {
  const Image im = RandomImage(96, 72, 3, 7);  // a multiple of sbin: no clamped border
  Image mirrored = im;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x)
      for (int c = 0; c < 3; ++c) mirrored.at(x, y, c) = im.at(im.width - 1 - x, y, c);
  const FeatureMap flipped = FlipHog(ComputeHog(im, 8));
  const FeatureMap direct = ComputeHog(mirrored, 8);
  ASSERT_EQ(flipped.data.size(), direct.data.size());
  for (size_t i = 0; i < direct.data.size(); ++i) EXPECT_NEAR(flipped.data[i], direct.data[i], 1e-4f) << i;
}

TEST(Hog, PaddingMarksTruncation) {
  const FeatureMap f = ComputeHog(RandomImage(64, 64, 1, 8), 8);
  const FeatureMap p = PadFeatures(f, 2, 3);
  EXPECT_EQ(p.width, f.width + 4);
  EXPECT_EQ(p.height, f.height + 6);
  EXPECT_EQ(p.cell(0, 0)[kHogTruncation], 1.f);
  EXPECT_EQ(p.cell(1, 0)[0], 0.f);
  EXPECT_EQ(p.cell(2, 3)[kHogTruncation], 0.f);
  for (int d = 0; d < kHogDims; ++d) EXPECT_EQ(p.cell(2, 3)[d], f.cell(0, 0)[d]);
}

// sbin 8, 5 levels per octave, padding 3 x 4 cells, 2 threads.
PyramidOptions TestPyramidOptions() {
  PyramidOptions opt;
  opt.sbin = 8;
  opt.interval = 5;
  opt.pad_x = 3;
  opt.pad_y = 4;
  opt.threads = 2;
  return opt;
}

TEST(Pyramid, LevelsScalesAndPartOctave) {
  const Image im = RandomImage(320, 240, 3, 9);
  const PyramidOptions opt = TestPyramidOptions();
  const FeaturePyramid pyr = BuildPyramid(im, opt);
  // 1 + floor(log(240 / 40) / log(2^(1/5))) = 1 + floor(12.9) = 13 root levels.
  ASSERT_EQ(pyr.levels.size(), 13u + 5u);
  EXPECT_DOUBLE_EQ(pyr.levels[0].cell_pixels, 4.0);
  EXPECT_DOUBLE_EQ(pyr.levels[5].cell_pixels, 8.0);
  EXPECT_NEAR(pyr.levels[10].cell_pixels, 16.0, 1e-9);
  // The part octave has twice the cells of the root level `interval` above it.
  for (int l = 0; l < 5; ++l) {
    const FeatureMap& part = pyr.levels[l].features;
    const FeatureMap& root = pyr.levels[l + 5].features;
    EXPECT_NEAR(part.width - 2 * opt.pad_x, 2 * (root.width - 2 * opt.pad_x) + 2, 2);
  }
  // The geometric mapping: cell u of level l starts at pixel (u + 1) * cell size.
  EXPECT_DOUBLE_EQ(pyr.ToImageX(5, opt.pad_x), 8.0);
}

// voc-release5's extra octave: `interval` levels of sbin / 4 features in
// front; every other level is the pyramid without it, moved up by `interval`.
TEST(Pyramid, ExtraOctaveAddsQuarterCellLevelsInFront) {
  const Image im = RandomImage(320, 240, 1, 4);
  PyramidOptions opt = TestPyramidOptions();
  const FeaturePyramid plain = BuildPyramid(im, opt);
  opt.extra_octave = true;
  const FeaturePyramid pyr = BuildPyramid(im, opt);
  ASSERT_EQ(pyr.levels.size(), plain.levels.size() + 5u);
  EXPECT_DOUBLE_EQ(pyr.levels[0].cell_pixels, 2.0);
  EXPECT_DOUBLE_EQ(pyr.levels[5].cell_pixels, 4.0);
  EXPECT_DOUBLE_EQ(pyr.levels[10].cell_pixels, 8.0);
  for (size_t l = 0; l < plain.levels.size(); ++l) {
    EXPECT_DOUBLE_EQ(pyr.levels[l + 5].cell_pixels, plain.levels[l].cell_pixels) << l;
    EXPECT_EQ(pyr.levels[l + 5].features.data, plain.levels[l].features.data) << l;
  }
  // The extra octave has twice the cells of the part octave above it.
  for (int l = 0; l < 5; ++l) {
    EXPECT_NEAR(pyr.levels[l].features.width - 2 * opt.pad_x, 2 * (pyr.levels[l + 5].features.width - 2 * opt.pad_x) + 2,
                2);
  }
  // Without a part octave there is no extra one either.
  opt.part_octave = false;
  EXPECT_EQ(BuildPyramid(im, opt).levels.size(), plain.levels.size() - 5u);
}

TEST(FilterResponse, EqualsTheDirectSum) {
  std::mt19937 rng(10);
  std::normal_distribution<float> n(0.f, 1.f);
  FeatureMap map(13, 9), filter(4, 3);
  for (float& v : map.data) v = n(rng);
  for (float& v : filter.data) v = n(rng);
  const Grid r = FilterResponse(map, filter);
  ASSERT_EQ(r.cols(), 10);
  ASSERT_EQ(r.rows(), 7);
  for (int y = 0; y < 7; ++y) {
    for (int x = 0; x < 10; ++x) {
      double s = 0;
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 4; ++i)
          for (int d = 0; d < kHogDims; ++d) s += map.cell(x + i, y + j)[d] * filter.cell(i, j)[d];
      EXPECT_NEAR(r(y, x), s, 1e-4);
    }
  }
  EXPECT_EQ(FilterResponse(filter, map).size(), 0);
}

}  // namespace
}  // namespace percept::recognition2d
