#include "components/xml_reader.hpp"

#include <cstring>

#include <libxml/parser.h>
#include <libxml/parserInternals.h>

#include <cstdarg>
#include <cstdio>
#include <limits>

#include "components/error.hpp"
#include "components/xml_line.hpp"
#include "components/variable.hpp"

namespace gpmpc::xml {

void DocumentDeleter::operator()(xmlDoc* doc) const { xmlFreeDoc(doc); }

namespace {

struct ParserDeleter {
  void operator()(xmlParserCtxt* c) const { xmlFreeParserCtxt(c); }
};

std::string trimmed(std::string message) {
  while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
  return message;
}

/// The read in progress on this thread, for libxml2's unstructured callbacks (it uses
/// them for a few errors, "huge text node" among them, which would otherwise go to
/// stderr). They carry no line: the parser's current one is taken.
struct Reading {
  std::vector<Message>* messages = nullptr;
  xmlParserCtxt* parser = nullptr;
};
thread_local Reading t_reading;

void unstructured(void* /*context*/, const char* format, ...) {
  if (t_reading.messages == nullptr) return;
  char buffer[1024];
  va_list args;
  va_start(args, format);
  std::vsnprintf(buffer, sizeof buffer, format, args);
  va_end(args);
  const long line = t_reading.parser != nullptr && t_reading.parser->input != nullptr ? t_reading.parser->input->line : 0;
  t_reading.messages->push_back({line, 0, in_own_words(buffer)});
}

/// Files never reach the network or the disk beyond themselves; libxml2 then reports
/// "failed to load external entity" through the collector.
xmlParserInputPtr refuse_external_entity(const char* /*url*/, const char* /*id*/, xmlParserCtxtPtr /*ctxt*/) {
  return nullptr;
}

/// Installs the collector and the entity loader for one read; restores libxml2's after.
class Scope {
 public:
  Scope(std::vector<Message>* messages, xmlParserCtxt* parser) : previous_loader_(xmlGetExternalEntityLoader()) {
    xmlSetStructuredErrorFunc(messages, collect_error);
    xmlSetExternalEntityLoader(refuse_external_entity);
    t_reading = {messages, parser};
  }
  ~Scope() {
    t_reading = {};
    xmlSetStructuredErrorFunc(nullptr, nullptr);
    xmlSetExternalEntityLoader(previous_loader_);
  }
  Scope(const Scope&) = delete;
  Scope& operator=(const Scope&) = delete;

 private:
  xmlExternalEntityLoader previous_loader_;
};

}  // namespace

std::string in_own_words(std::string message) {
  message = trimmed(std::move(message));
  if (message.find("huge text node") != std::string::npos) {
    return "a text of more than 10,000,000 characters (the XML parser's limit)";
  }
  if (message.find("Comment too big") != std::string::npos) {
    return "a comment of more than 10,000,000 characters (the XML parser's limit)";
  }
  for (const char* advice : {", use XML_PARSE_HUGE option", " use XML_PARSE_HUGE option", "use XML_PARSE_HUGE option"}) {
    const auto at = message.find(advice);
    if (at != std::string::npos) return trimmed(message.erase(at)) + " (the XML parser's limit)";
  }
  return message;
}

void collect_error(void* user, xmlErrorPtr error) {
  auto* messages = static_cast<std::vector<Message>*>(user);
  if (messages == nullptr || error == nullptr) return;
  // Schema errors name a node: its line, counted as xml_line counts (exact past 65535).
  const long line = error->domain == XML_FROM_SCHEMASV && error->node != nullptr
                        ? xml_line(static_cast<const xmlNode*>(error->node))
                        : error->line;
  const int column = error->domain == XML_FROM_PARSER && error->int2 > 0 ? error->int2 : 0;
  messages->push_back({line, column, in_own_words(error->message != nullptr ? error->message : "unknown XML error")});
}

ReadResult read_xml(std::string_view content, const std::string& file) {
  ReadResult result;
  require(content.size() <= static_cast<std::size_t>(std::numeric_limits<int>::max()), ErrorCode::bad_argument,
          file + ": larger than the XML parser can read");
  std::unique_ptr<xmlParserCtxt, ParserDeleter> parser(xmlNewParserCtxt());
  require(parser != nullptr, ErrorCode::io_error, file + ": cannot create an XML parser (out of memory)");
  parser->sax->error = unstructured;
  parser->sax->warning = nullptr;
  parser->vctxt.error = unstructured;
  parser->vctxt.warning = nullptr;
  long stop_line = 0;
  {
    const Scope scope(&result.messages, parser.get());
    // No XML_PARSE_NOENT (entities stay unexpanded), no DTD loading, no network.
    result.doc.reset(xmlCtxtReadMemory(parser.get(), content.data(), static_cast<int>(content.size()), file.c_str(),
                                       nullptr, XML_PARSE_NONET | XML_PARSE_NOCDATA | XML_PARSE_BIG_LINES | XML_PARSE_COMPACT));
    stop_line = parser->input != nullptr ? parser->input->line : 0;
  }
  // A parse that stopped early (an error libxml2 reports only through errNo) returns a
  // truncated document: a failure too.
  if (result.doc == nullptr || parser->wellFormed == 0 || parser->errNo != XML_ERR_OK) {
    result.doc.reset();
    if (result.messages.empty()) {
      result.messages.push_back({stop_line > 0 ? stop_line : 1, 0, "not a well-formed XML document (the parser stopped here)"});
    }
    return result;
  }
  if (result.doc->intSubset != nullptr || result.doc->extSubset != nullptr) {
    const auto pos = content.find("<!DOCTYPE");
    long line = 1;
    for (std::size_t i = 0; i < (pos == std::string_view::npos ? 0 : pos); ++i) line += content[i] == '\n' ? 1 : 0;
    result.doctype_line = line;
  }
  return result;
}

std::optional<double> parse_double(std::string_view raw) {
  const auto text = trim_xml_space(raw);
  if (text == "INF" || text == "+INF") return std::numeric_limits<double>::infinity();
  if (text == "-INF") return -std::numeric_limits<double>::infinity();
  if (text == "NaN") return std::numeric_limits<double>::quiet_NaN();
  if (text == "nan" || text == "inf" || text == "+inf" || text == "-inf") return std::nullopt;  // not XSD
  // from_chars takes no '+'; XSD allows one, before a digit or '.'.
  std::string_view body = text;
  if (!body.empty() && body.front() == '+') {
    body.remove_prefix(1);
    if (!body.empty() && (body.front() == '+' || body.front() == '-')) return std::nullopt;
  }
  const auto v = parse_value(ValueType::real, body);
  if (!v) return std::nullopt;
  return std::get<double>(*v);
}

std::optional<std::string> attribute(const xmlNode* node, const char* name) {
  xmlChar* value = xmlGetNoNsProp(node, reinterpret_cast<const xmlChar*>(name));
  if (value == nullptr) return std::nullopt;
  std::string text(reinterpret_cast<const char*>(value));
  xmlFree(value);
  return text;
}

bool is_element(const xmlNode* node, const char* name) {
  return node->type == XML_ELEMENT_NODE && std::strcmp(reinterpret_cast<const char*>(node->name), name) == 0;
}

}  // namespace gpmpc::xml
