#pragma once
/// @file
/// The one way gpmpc reads an XML document: scenarios, GP model files and FMUs'
/// modelDescription.xml all go through read_xml.
///
///  - No network, no DTD loading, no entity expansion (XML_PARSE_NOENT is never set),
///    and every external entity refused. A DOCTYPE is reported, for the caller to refuse.
///  - Exact line numbers past 65535 (XML_PARSE_BIG_LINES; see xml_line.hpp).
///  - Every libxml2 message, structured or not, is collected with its line, in the
///    project's words (no "use XML_PARSE_HUGE option" advice). None reaches stderr.
///  - A parse that stopped early is a failure, never a truncated document.
///
/// The collector is per call and per thread: concurrent reads on several threads (a
/// study's runs loading their model files) do not mix their messages.

#include <libxml/tree.h>
#include <libxml/xmlerror.h>

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace gpmpc::xml {

struct Message {
  long line = 0;
  int column = 0;  ///< 0: unknown
  std::string text;
};

struct DocumentDeleter {
  void operator()(xmlDoc* doc) const;
};
using Document = std::unique_ptr<xmlDoc, DocumentDeleter>;

struct ReadResult {
  /// Null when the parse failed or stopped early (then `messages` is not empty).
  Document doc;
  /// Every message of the parse, in order. With a document they are recoverable errors
  /// or warnings; callers treat them as errors.
  std::vector<Message> messages;
  /// The line of a DOCTYPE declaration, 0 when there is none.
  long doctype_line = 0;
};

/// Parses `content`; `file` names it in libxml2's own bookkeeping only.
ReadResult read_xml(std::string_view content, const std::string& file);

/// An xs:double attribute's value: XSD whitespace collapse, its spellings INF, +INF,
/// -INF and NaN, otherwise the project's strict parser (the whole token, within double
/// range); nullopt otherwise (also for C's "inf" and "nan", which XSD does not spell).
std::optional<double> parse_double(std::string_view raw);

/// libxml2's wording where it gives advice that does not apply to a gpmpc file, in the
/// project's words; anything else unchanged (trailing blanks removed).
std::string in_own_words(std::string message);

/// A structured-error callback (e.g. for a schema validator) that appends to the
/// std::vector<Message> `user` points to. Schema errors take their node's line.
void collect_error(void* user, xmlErrorPtr error);

/// The value of `node`'s attribute `name` that has no namespace (as every attribute
/// gpmpc reads is; a namespaced one of that name is another attribute), or nullopt.
std::optional<std::string> attribute(const xmlNode* node, const char* name);

/// Whether `node` is an element of that (local) name, in any namespace.
bool is_element(const xmlNode* node, const char* name);

}  // namespace gpmpc::xml
