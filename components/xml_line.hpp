#pragma once
/// @file
/// The line of an XML element, as every gpmpc message names it. Documents are parsed
/// with XML_PARSE_BIG_LINES, so libxml2 keeps exact lines past 65535, but for text
/// nodes only: xmlGetLineNo of an element there answers from the text after it, one
/// line late. The text before an element ends where the element starts, and a text
/// node's line is the one it ends on, so that is the element's line.

#include <libxml/tree.h>

namespace gpmpc {

inline long xml_line(const xmlNode* node) {
  if (node == nullptr) return 0;
  if (node->line < 65535) return node->line;
  if (node->prev != nullptr && node->prev->type == XML_TEXT_NODE) {
    if (const long line = xmlGetLineNo(node->prev); line > 0) return line;
  }
  return xmlGetLineNo(node);
}

}  // namespace gpmpc
