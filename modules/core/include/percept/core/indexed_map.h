// A map from a typed id to a value that keeps insertion order. COLMAP models
// are written in the order they were read, so text round trips are
// byte-identical. Erase is O(1) (a tombstone); iteration skips erased slots.
#pragma once

#include <cstddef>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

namespace percept {

template <typename Id, typename T>
class IndexedMap {
 public:
  bool Contains(Id id) const { return index_.count(id) != 0; }
  size_t size() const { return index_.size(); }
  bool empty() const { return index_.empty(); }

  // Inserts or replaces; a new id goes to the end of the order.
  T& Insert(Id id, T value) {
    auto it = index_.find(id);
    if (it != index_.end()) {
      *slots_[it->second] = std::move(value);
      return *slots_[it->second];
    }
    index_.emplace(id, slots_.size());
    ids_.push_back(id);
    slots_.emplace_back(std::move(value));
    return *slots_.back();
  }
  bool Erase(Id id) {
    auto it = index_.find(id);
    if (it == index_.end()) return false;
    slots_[it->second].reset();
    index_.erase(it);
    if (slots_.size() > 64 && index_.size() * 2 < slots_.size()) Compact();
    return true;
  }
  const T* Find(Id id) const {
    auto it = index_.find(id);
    return it == index_.end() ? nullptr : &*slots_[it->second];
  }
  T* Find(Id id) {
    auto it = index_.find(id);
    return it == index_.end() ? nullptr : &*slots_[it->second];
  }
  const T& at(Id id) const { return *slots_.at(index_.at(id)); }
  T& at(Id id) { return *slots_.at(index_.at(id)); }
  void clear() {
    ids_.clear();
    slots_.clear();
    index_.clear();
  }

  template <typename SlotIt, typename Ref>
  class IteratorBase {
   public:
    IteratorBase(SlotIt it, SlotIt end) : it_(it), end_(end) { Skip(); }
    Ref operator*() const { return **it_; }
    auto operator->() const { return &**it_; }
    IteratorBase& operator++() {
      ++it_;
      Skip();
      return *this;
    }
    bool operator!=(const IteratorBase& o) const { return it_ != o.it_; }
    bool operator==(const IteratorBase& o) const { return it_ == o.it_; }

   private:
    void Skip() {
      while (it_ != end_ && !it_->has_value()) ++it_;
    }
    SlotIt it_, end_;
  };
  using iterator = IteratorBase<typename std::vector<std::optional<T>>::iterator, T&>;
  using const_iterator =
      IteratorBase<typename std::vector<std::optional<T>>::const_iterator, const T&>;
  iterator begin() { return iterator(slots_.begin(), slots_.end()); }
  iterator end() { return iterator(slots_.end(), slots_.end()); }
  const_iterator begin() const { return const_iterator(slots_.begin(), slots_.end()); }
  const_iterator end() const { return const_iterator(slots_.end(), slots_.end()); }

 private:
  void Compact() {
    std::vector<std::optional<T>> kept;
    std::vector<Id> kept_ids;
    kept.reserve(index_.size());
    kept_ids.reserve(index_.size());
    for (size_t i = 0; i < slots_.size(); ++i) {
      if (!slots_[i].has_value()) continue;
      index_[ids_[i]] = kept.size();
      kept.emplace_back(std::move(slots_[i]));
      kept_ids.push_back(ids_[i]);
    }
    slots_ = std::move(kept);
    ids_ = std::move(kept_ids);
  }

  std::vector<std::optional<T>> slots_;
  std::vector<Id> ids_;
  std::unordered_map<Id, size_t> index_;
};

}  // namespace percept
