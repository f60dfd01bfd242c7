// Tests for percept/core/indexed_map.h: insertion order, replace in place,
// erase with tombstones, compaction, lookups.
#include "percept/core/indexed_map.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "percept/core/ids.h"

namespace percept {
namespace {

struct Item {
  ImageId id;
  std::string name;
};

using Map = IndexedMap<ImageId, Item>;

Item MakeItem(uint32_t id, const std::string& suffix = "") {
  return Item{ImageId(id), "item" + std::to_string(id) + suffix};
}

// The ids in iteration order.
std::vector<uint32_t> Order(const Map& map) {
  std::vector<uint32_t> ids;
  for (const Item& item : map) ids.push_back(item.id.value());
  return ids;
}

TEST(IndexedMapTest, EmptyMap) {
  Map map;
  EXPECT_TRUE(map.empty());
  EXPECT_EQ(map.size(), 0u);
  EXPECT_TRUE(map.begin() == map.end());
  EXPECT_EQ(map.Find(ImageId(1)), nullptr);
  EXPECT_FALSE(map.Contains(ImageId(1)));
  EXPECT_FALSE(map.Erase(ImageId(1)));
}

TEST(IndexedMapTest, KeepsInsertionOrderNotIdOrder) {
  Map map;
  for (uint32_t id : {42u, 7u, 1000u, 3u, 0u, 99u})
    map.Insert(ImageId(id), MakeItem(id));
  EXPECT_EQ(map.size(), 6u);
  EXPECT_FALSE(map.empty());
  EXPECT_EQ(Order(map), std::vector<uint32_t>({42, 7, 1000, 3, 0, 99}));
  for (uint32_t id : {42u, 7u, 1000u, 3u, 0u, 99u}) {
    EXPECT_TRUE(map.Contains(ImageId(id)));
    ASSERT_NE(map.Find(ImageId(id)), nullptr);
    EXPECT_EQ(map.Find(ImageId(id))->name, "item" + std::to_string(id));
    EXPECT_EQ(map.at(ImageId(id)).id, ImageId(id));
  }
}

TEST(IndexedMapTest, InsertReturnsReferenceToStoredValue) {
  Map map;
  Item& stored = map.Insert(ImageId(5), MakeItem(5));
  stored.name = "changed";
  EXPECT_EQ(map.at(ImageId(5)).name, "changed");
  Item& replaced = map.Insert(ImageId(5), MakeItem(5, "-again"));
  EXPECT_EQ(replaced.name, "item5-again");
}

TEST(IndexedMapTest, ReplaceKeepsPosition) {
  Map map;
  for (uint32_t id : {1u, 2u, 3u, 4u}) map.Insert(ImageId(id), MakeItem(id));
  map.Insert(ImageId(2), MakeItem(2, "-new"));
  EXPECT_EQ(map.size(), 4u);
  EXPECT_EQ(Order(map), std::vector<uint32_t>({1, 2, 3, 4}));
  EXPECT_EQ(map.at(ImageId(2)).name, "item2-new");
  std::vector<std::string> names;
  for (const Item& item : map) names.push_back(item.name);
  EXPECT_EQ(names,
            std::vector<std::string>({"item1", "item2-new", "item3", "item4"}));
}

TEST(IndexedMapTest, EraseSkipsErasedInIteration) {
  Map map;
  for (uint32_t id = 1; id <= 6; ++id) map.Insert(ImageId(id), MakeItem(id));
  EXPECT_TRUE(map.Erase(ImageId(1)));    // first
  EXPECT_TRUE(map.Erase(ImageId(4)));    // middle
  EXPECT_TRUE(map.Erase(ImageId(6)));    // last
  EXPECT_FALSE(map.Erase(ImageId(4)));   // already gone
  EXPECT_FALSE(map.Erase(ImageId(77)));  // never there
  EXPECT_EQ(map.size(), 3u);
  EXPECT_EQ(Order(map), std::vector<uint32_t>({2, 3, 5}));
  EXPECT_EQ(map.Find(ImageId(4)), nullptr);
  EXPECT_FALSE(map.Contains(ImageId(1)));
  EXPECT_THROW(map.at(ImageId(6)), std::out_of_range);
  // Counting with iterators agrees with size().
  size_t n = 0;
  for (auto it = map.begin(); it != map.end(); ++it) ++n;
  EXPECT_EQ(n, map.size());
}

TEST(IndexedMapTest, EraseEverythingThenIterate) {
  Map map;
  for (uint32_t id = 0; id < 10; ++id) map.Insert(ImageId(id), MakeItem(id));
  for (uint32_t id = 0; id < 10; ++id) {
    EXPECT_TRUE(map.Erase(ImageId(id)));
  }
  EXPECT_TRUE(map.empty());
  EXPECT_TRUE(Order(map).empty());
  EXPECT_TRUE(map.begin() == map.end());
}

TEST(IndexedMapTest, ReinsertAfterEraseGoesToTheEnd) {
  Map map;
  for (uint32_t id : {1u, 2u, 3u}) map.Insert(ImageId(id), MakeItem(id));
  map.Erase(ImageId(1));
  map.Insert(ImageId(1), MakeItem(1, "-back"));
  EXPECT_EQ(Order(map), std::vector<uint32_t>({2, 3, 1}));
  EXPECT_EQ(map.at(ImageId(1)).name, "item1-back");
}

TEST(IndexedMapTest, IteratorModifiesValues) {
  Map map;
  for (uint32_t id : {3u, 1u, 2u}) map.Insert(ImageId(id), MakeItem(id));
  for (Item& item : map) item.name += "!";
  auto it = map.begin();
  EXPECT_EQ(it->name, "item3!");
  ++it;
  EXPECT_EQ((*it).name, "item1!");
  EXPECT_EQ(map.Find(ImageId(2))->name, "item2!");
}

TEST(IndexedMapTest, CompactionAfterManyErasesKeepsOrderAndLookups) {
  Map map;
  // Ids in a scrambled order so order and id differ.
  std::vector<uint32_t> ids;
  for (uint32_t k = 0; k < 500; ++k) ids.push_back((k * 7919u) % 1009u);
  for (uint32_t id : ids) map.Insert(ImageId(id), MakeItem(id));
  ASSERT_EQ(map.size(), 500u);

  // Erase 9 in 10: far more than half the slots become tombstones, so the
  // map compacts (possibly several times) along the way.
  std::vector<uint32_t> kept;
  for (size_t k = 0; k < ids.size(); ++k) {
    if (k % 10 == 3) {
      kept.push_back(ids[k]);
    } else {
      ASSERT_TRUE(map.Erase(ImageId(ids[k]))) << ids[k];
    }
  }
  EXPECT_EQ(map.size(), kept.size());
  EXPECT_EQ(Order(map), kept);
  for (uint32_t id : kept) {
    const Item* item = map.Find(ImageId(id));
    ASSERT_NE(item, nullptr) << id;
    EXPECT_EQ(item->id, ImageId(id));
    EXPECT_EQ(item->name, "item" + std::to_string(id));
  }
  for (size_t k = 0; k < ids.size(); ++k) {
    if (k % 10 != 3) {
      EXPECT_EQ(map.Find(ImageId(ids[k])), nullptr) << ids[k];
    }
  }

  // After compaction: replace keeps the position, new ids go to the end,
  // erase still works.
  map.Insert(ImageId(kept[2]), MakeItem(kept[2], "-replaced"));
  map.Insert(ImageId(5000), MakeItem(5000));
  EXPECT_TRUE(map.Erase(ImageId(kept[0])));
  std::vector<uint32_t> expected(kept.begin() + 1, kept.end());
  expected.push_back(5000);
  EXPECT_EQ(Order(map), expected);
  EXPECT_EQ(map.at(ImageId(kept[2])).name,
            "item" + std::to_string(kept[2]) + "-replaced");
  EXPECT_EQ(map.at(ImageId(5000)).name, "item5000");
}

// Random inserts, replaces and erases against a plain vector model.
TEST(IndexedMapTest, RandomOperationsMatchReferenceModel) {
  Map map;
  std::vector<std::pair<uint32_t, std::string>> model;  // in order
  std::mt19937 rng(2024);
  std::uniform_int_distribution<uint32_t> id_dist(0, 199);
  std::uniform_int_distribution<int> op_dist(0, 9);
  for (int step = 0; step < 20000; ++step) {
    const uint32_t id = id_dist(rng);
    auto it = std::find_if(model.begin(), model.end(),
                           [&](const auto& e) { return e.first == id; });
    if (op_dist(rng) < 4) {
      const bool erased = map.Erase(ImageId(id));
      EXPECT_EQ(erased, it != model.end()) << "step " << step;
      if (it != model.end()) model.erase(it);
    } else {
      const std::string name = "v" + std::to_string(step);
      map.Insert(ImageId(id), Item{ImageId(id), name});
      if (it != model.end()) {
        it->second = name;
      } else {
        model.emplace_back(id, name);
      }
    }
    if (step % 97 == 0 || step == 19999) {
      ASSERT_EQ(map.size(), model.size()) << "step " << step;
      std::vector<std::pair<uint32_t, std::string>> actual;
      for (const Item& item : map)
        actual.emplace_back(item.id.value(), item.name);
      ASSERT_EQ(actual, model) << "step " << step;
    }
  }
  for (uint32_t id = 0; id < 200; ++id) {
    auto it = std::find_if(model.begin(), model.end(),
                           [&](const auto& e) { return e.first == id; });
    const Item* found = map.Find(ImageId(id));
    if (it == model.end()) {
      EXPECT_EQ(found, nullptr) << id;
    } else {
      ASSERT_NE(found, nullptr) << id;
      EXPECT_EQ(found->name, it->second);
    }
  }
}

TEST(IndexedMapTest, ClearEmptiesTheMap) {
  Map map;
  for (uint32_t id = 0; id < 100; ++id) map.Insert(ImageId(id), MakeItem(id));
  map.clear();
  EXPECT_TRUE(map.empty());
  EXPECT_EQ(map.Find(ImageId(5)), nullptr);
  EXPECT_TRUE(map.begin() == map.end());
  map.Insert(ImageId(5), MakeItem(5));
  EXPECT_EQ(Order(map), std::vector<uint32_t>({5}));
}

TEST(IndexedMapTest, ConstAccess) {
  Map map;
  for (uint32_t id : {9u, 8u}) map.Insert(ImageId(id), MakeItem(id));
  const Map& cmap = map;
  EXPECT_EQ(cmap.Find(ImageId(8))->name, "item8");
  EXPECT_EQ(cmap.Find(ImageId(1)), nullptr);
  EXPECT_EQ(cmap.at(ImageId(9)).name, "item9");
  EXPECT_THROW(cmap.at(ImageId(1)), std::out_of_range);
  EXPECT_EQ(Order(cmap), std::vector<uint32_t>({9, 8}));
}

}  // namespace
}  // namespace percept
