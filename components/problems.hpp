#pragma once
/// @file
/// Problems found in an input file, collected as "file:line: message" and thrown
/// together as one Error(bad_scenario): the scenario loader and the SSP reader.

#include <map>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "components/error.hpp"

namespace gpmpc {

class Problems {
 public:
  explicit Problems(std::string file) : file_(std::move(file)) {}
  void add(int line, const std::string& message) {
    items_.push_back(file_ + ":" + std::to_string(line) + ": " + message);
  }
  /// A problem at a line of another file than this one (empty: this one).
  void add_in(const std::string& file, int line, const std::string& message) {
    items_.push_back((file.empty() ? file_ : file) + ":" + std::to_string(line) + ": " + message);
  }
  void add_raw(std::string text) { items_.push_back(std::move(text)); }
  /// One problem for the names of one line that fail for one reason (a bus whose
  /// preview variables a reference does not have): the first is reported with the count
  /// of the others and the last of them, and with the hint of the last, which names the
  /// largest requirement when the names come in declaration order. The message reads
  /// head [", nor N more that this line names (the last 'NAME')"] [" (" hint ")"] tail.
  void add_grouped(int line, const std::string& key, const std::string& head, const std::string& name,
                   const std::string& hint, const std::string& tail) {
    const std::string k = std::to_string(line) + '\n' + key;
    auto it = groups_.find(k);
    if (it == groups_.end()) {
      it = groups_.emplace(k, Group{items_.size(), file_ + ":" + std::to_string(line) + ": " + head, tail, {}, {}, 0})
               .first;
      items_.emplace_back();
    } else {
      ++it->second.more;
      it->second.last = name;
    }
    Group& g = it->second;
    g.hint = hint;
    items_[g.item] = g.head +
                     (g.more == 0 ? std::string()
                                  : ", nor " + std::to_string(g.more) + " more that this line names (the last '" +
                                        g.last + "')") +
                     (g.hint.empty() ? std::string() : " (" + g.hint + ")") + g.tail;
  }
  /// Every problem of `other`, after these.
  void add_all(const Problems& other) { items_.insert(items_.end(), other.items_.begin(), other.items_.end()); }
  [[nodiscard]] const std::string& file() const noexcept { return file_; }
  [[nodiscard]] bool empty() const noexcept { return items_.empty(); }
  /// A component that could not be made (its FMU does not load, its type is unknown):
  /// its problem is reported once, and references to it add nothing more.
  void mark_missing(std::string component) { missing_.insert(std::move(component)); }
  [[nodiscard]] bool is_missing(std::string_view component) const { return missing_.count(component) != 0; }
  void throw_if_any() const {
    if (items_.empty()) return;
    std::string text;
    for (const auto& item : items_) text += (text.empty() ? "" : "\n") + item;
    throw Error(ErrorCode::bad_scenario, text);
  }

 private:
  std::string file_;
  std::vector<std::string> items_;
  std::set<std::string, std::less<>> missing_;
  struct Group {
    std::size_t item;
    std::string head, tail, last, hint;
    int more;
  };
  std::map<std::string, Group> groups_;
};

}  // namespace gpmpc
