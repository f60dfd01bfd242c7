// LZF (Marc Lehmann's liblzf format), the compression of PCD
// `DATA binary_compressed` bodies. Only the decompressor is needed: percept
// writes PCD as ascii or binary.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace percept::cloud {

// Decompresses `in_size` bytes of LZF data into `out`, which has room for
// exactly `out_size` bytes. Every read and write is bounds-checked: corrupt
// data never reads or writes out of range. On success returns true and sets
// `*written`. On failure returns false and describes the problem in `*error`
// with the offset into the compressed data.
bool LzfDecompress(const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size,
                   size_t* written, std::string* error);

// The largest output `in_size` bytes of LZF data can expand to: a
// back-reference of at most 264 bytes costs 3 bytes. Used to bound a size
// read from a file before allocating.
inline uint64_t LzfMaxDecompressedSize(uint64_t in_size) { return in_size * 88 + 1; }

}  // namespace percept::cloud
