#pragma once
/// @file
/// A component's state as bytes (Component::save_state): a writer and a checked reader
/// for plain values and strings, in the machine's own byte order. The bytes are meant
/// for rollback within one build on one machine (FMI get/set and serialize FMU state),
/// not for archiving.

#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>

#include "components/error.hpp"
#include "components/variable.hpp"

namespace gpmpc {

class StateWriter {
 public:
  /// A scalar or an array of scalars (no struct: its padding bytes would be
  /// indeterminate, and a bool inside one would escape the reader's check).
  template <class T>
  void pod(const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    if constexpr (std::is_same_v<T, bool>) {
      bytes_.push_back(value ? '\1' : '\0');
    } else {
      bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
    }
  }
  void text(std::string_view s) {
    pod(static_cast<std::uint64_t>(s.size()));
    bytes_.append(s);
  }
  /// A variable's value: its type's index in Value, then the value.
  void value(const Value& v) {
    pod(static_cast<std::int32_t>(v.index()));
    std::visit(
        [&](const auto& x) {
          if constexpr (std::is_same_v<std::decay_t<decltype(x)>, std::string>) {
            text(x);
          } else {
            pod(x);
          }
        },
        v);
  }
  [[nodiscard]] std::string take() { return std::move(bytes_); }

 private:
  std::string bytes_;
};

class StateReader {
 public:
  /// `owner` names the component in messages.
  StateReader(std::string_view bytes, std::string owner) : bytes_(bytes), owner_(std::move(owner)) {}
  /// The reader views the bytes: a temporary string would be gone before they are read.
  StateReader(std::string&& bytes, std::string owner) = delete;
  template <class T>
  T pod() {
    static_assert(std::is_trivially_copyable_v<T>);
    if constexpr (std::is_same_v<T, bool>) {
      // A bool's byte must be 0 or 1: any other bit pattern is no bool (undefined
      // behaviour to use), so a corrupted state is refused here.
      const auto byte = pod<unsigned char>();
      if (byte > 1) fail("a Boolean stored as " + std::to_string(byte));
      return byte == 1;
    }
    need(sizeof(T));
    alignas(T) unsigned char raw[sizeof(T)];
    std::memcpy(raw, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return std::bit_cast<T>(raw);
  }
  std::string text() {
    const auto n = pod<std::uint64_t>();
    need(n);
    std::string s(bytes_.substr(pos_, n));
    pos_ += n;
    return s;
  }
  /// A value written by StateWriter::value; its type index is checked.
  Value value() {
    switch (pod<std::int32_t>()) {
      case 0: return pod<double>();
      case 1: return pod<std::int32_t>();
      case 2: return pod<bool>();
      case 3: return text();
      default: fail("bad value kind");
    }
  }
  /// Bytes read so far.
  [[nodiscard]] std::size_t position() const noexcept { return pos_; }
  void expect_end() const {
    if (pos_ != bytes_.size()) fail("trailing bytes");
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw Error(ErrorCode::bad_argument, owner_ + ": not a saved state of this component (" + why + ")");
  }

 private:
  void need(std::uint64_t n) const {
    if (n > bytes_.size() - pos_) fail("truncated");
  }
  std::string_view bytes_;
  std::string owner_;
  std::size_t pos_ = 0;
};

}  // namespace gpmpc
