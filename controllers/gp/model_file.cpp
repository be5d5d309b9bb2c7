#include "controllers/gp/model_file.hpp"

#include <libxml/parser.h>
#include <libxml/tree.h>

#include <charconv>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "components/error.hpp"
#include "components/variable.hpp"
#include "components/xml_line.hpp"
#include "components/xml_reader.hpp"
#include "components/recorders.hpp"
#include "controllers/gp/model_text.hpp"

namespace gpmpc::gp {

namespace {

using Doc = xml::Document;

const xmlChar* X(const char* s) { return reinterpret_cast<const xmlChar*>(s); }

void set(xmlNode* node, const char* name, const std::string& value) { xmlNewProp(node, X(name), X(value.c_str())); }

std::string join(const Eigen::Ref<const Vector>& v) {
  std::string s;
  for (Eigen::Index i = 0; i < v.size(); ++i) s += (i ? " " : "") + format_real(v(i));
  return s;
}

std::string rows_text(const Matrix& m) {
  std::string s = "\n";
  for (Eigen::Index i = 0; i < m.rows(); ++i) s += join(m.row(i).transpose()) + "\n";
  return s;
}

class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}
  [[noreturn]] void fail(xmlNode* node, const std::string& message) const {
    throw Error(ErrorCode::bad_model_file,
                file_ + ":" + std::to_string(xml_line(node)) + ": " + message);
  }
  std::string attribute(xmlNode* node, const char* name) const {
    xmlChar* v = xmlGetProp(node, X(name));
    if (v == nullptr) fail(node, std::string("<") + reinterpret_cast<const char*>(node->name) + "> needs the attribute '" + name + "'");
    std::string s(reinterpret_cast<const char*>(v));
    xmlFree(v);
    return s;
  }
  double real(xmlNode* node, const char* name) const { return parse(node, attribute(node, name), name); }
  double parse(xmlNode* node, const std::string& text, const std::string& what) const {
    double v = 0;
    const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
    if (r.ec != std::errc{} || r.ptr != text.data() + text.size() || !std::isfinite(v)) {
      fail(node, what + ": '" + text + "' is not a finite number");
    }
    return v;
  }
  std::vector<double> numbers(xmlNode* node) const {
    xmlChar* content = xmlNodeGetContent(node);
    std::istringstream in(reinterpret_cast<const char*>(content));
    xmlFree(content);
    std::vector<double> out;
    for (std::string token; in >> token;) out.push_back(parse(node, token, "value"));
    return out;
  }

 private:
  std::string file_;
};

bool named(xmlNode* n, const char* name) {
  return n->type == XML_ELEMENT_NODE && std::strcmp(reinterpret_cast<const char*>(n->name), name) == 0;
}

// A target's <training> report: metadata only, but read as strictly as the rest.
GpModel::TrainingReport read_report(const Reader& r, xmlNode* n) {
  GpModel::TrainingReport report;
  report.log_evidence = r.real(n, "log_evidence");
  report.gradient_norm = r.real(n, "gradient_norm");
  if (report.gradient_norm < 0) r.fail(n, "gradient_norm: " + format_real(report.gradient_norm) + " must not be negative");
  auto count = [&](const char* name) {
    const std::string text = r.attribute(n, name);
    const auto v = parse_unsigned(trim_xml_space(text));
    if (!v || *v > 1'000'000) r.fail(n, std::string(name) + "=\"" + text + "\": expected a whole number from 0 to 1000000");
    return static_cast<int>(*v);
  };
  report.starts = count("starts");
  report.converged_starts = count("converged_starts");
  if (report.converged_starts > report.starts) {
    r.fail(n, "converged_starts=" + std::to_string(report.converged_starts) + " exceeds starts=" + std::to_string(report.starts));
  }
  std::istringstream in(r.attribute(n, "active_bounds"));
  for (std::string token; in >> token;) report.active_bounds.push_back(token);
  if (xmlHasProp(n, X("evidence_rows")) != nullptr) {
    report.evidence_rows = count("evidence_rows");
    if (report.evidence_rows < 1) r.fail(n, "evidence_rows=\"0\": expected the rows the evidence was fitted on, at least 1");
  }
  return report;
}

}  // namespace

void write_model(const GpModel& model, const std::filesystem::path& path) {
  Doc doc(xmlNewDoc(X("1.0")));
  xmlNode* root = xmlNewNode(nullptr, X("gp_model"));
  xmlDocSetRootElement(doc.get(), root);
  set(root, "format", "gpmpc-gp/1");
  set(root, "scaling", std::string(to_string(model.scaling())));
  set(root, "kind", model.inducing_inputs() ? "sparse" : "full");
  if (model.sample_period()) set(root, "period", format_real(*model.sample_period()));
  if (!model.training_options().empty()) {
    xmlNode* n = xmlNewChild(root, nullptr, X("trained_with"), nullptr);
    for (const auto& [name, value] : model.training_options()) set(n, name.c_str(), value);
  }
  for (std::size_t j = 0; j < model.input_names().size(); ++j) {
    xmlNode* n = xmlNewChild(root, nullptr, X("input"), nullptr);
    set(n, "name", model.input_names()[j]);
    set(n, "offset", format_real(model.input_scaling().offset(static_cast<Eigen::Index>(j))));
    set(n, "scale", format_real(model.input_scaling().scale(static_cast<Eigen::Index>(j))));
  }
  for (std::size_t a = 0; a < model.target_names().size(); ++a) {
    const auto& h = model.gps()[a].hyperparameters();
    xmlNode* n = xmlNewChild(root, nullptr, X("target"), nullptr);
    set(n, "name", model.target_names()[a]);
    set(n, "offset", format_real(model.target_scaling().offset(static_cast<Eigen::Index>(a))));
    set(n, "scale", format_real(model.target_scaling().scale(static_cast<Eigen::Index>(a))));
    set(n, "log_signal_std", format_real(h.log_signal_std));
    set(n, "log_noise_std", format_real(h.log_noise_std));
    xmlNewTextChild(n, nullptr, X("log_lengthscale"), X(join(h.log_lengthscale).c_str()));
    if (const auto& W = model.linear_mean()) {
      const Vector w = W->row(static_cast<Eigen::Index>(a)).transpose();
      xmlNewTextChild(n, nullptr, X("linear_mean"), X(join(w).c_str()));
    }
    if (!model.training_reports().empty()) {
      const auto& report = model.training_reports()[a];
      xmlNode* t = xmlNewChild(n, nullptr, X("training"), nullptr);
      set(t, "log_evidence", format_real(report.log_evidence));
      set(t, "gradient_norm", format_real(report.gradient_norm));
      set(t, "starts", std::to_string(report.starts));
      set(t, "converged_starts", std::to_string(report.converged_starts));
      std::string bounds;
      for (const auto& b : report.active_bounds) bounds += (bounds.empty() ? "" : " ") + b;
      set(t, "active_bounds", bounds);
      if (report.evidence_rows > 0) set(t, "evidence_rows", std::to_string(report.evidence_rows));
    }
  }
  xmlNode* xi = xmlNewTextChild(root, nullptr, X("training_inputs"), X(rows_text(model.training_inputs()).c_str()));
  set(xi, "rows", std::to_string(model.training_inputs().rows()));
  xmlNode* yi = xmlNewTextChild(root, nullptr, X("training_targets"), X(rows_text(model.training_targets()).c_str()));
  set(yi, "rows", std::to_string(model.training_targets().rows()));
  if (const auto& Z = model.inducing_inputs()) {
    xmlNode* zi = xmlNewTextChild(root, nullptr, X("inducing_inputs"), X(rows_text(*Z).c_str()));
    set(zi, "rows", std::to_string(Z->rows()));
  }
  xmlChar* buffer = nullptr;
  int size = 0;
  xmlDocDumpFormatMemoryEnc(doc.get(), &buffer, &size, "UTF-8", 1);
  require(buffer != nullptr && size > 0, ErrorCode::io_error, "cannot write model file '" + path.string() + "': out of memory");
  const std::string bytes(reinterpret_cast<const char*>(buffer), static_cast<std::size_t>(size));
  xmlFree(buffer);
  write_output_file(path, "model file", bytes);
}

namespace {

GpModel parse_model_xml(const std::string& text, const std::string& file) {
  auto read = xml::read_xml(text, file);
  if (read.doc == nullptr || !read.messages.empty()) {
    const auto& m = read.messages.front();
    throw Error(ErrorCode::bad_model_file, file + ":" + std::to_string(m.line) + ": not a well-formed XML document (" + m.text + ")");
  }
  const Doc doc = std::move(read.doc);
  const Reader r(file);
  if (read.doctype_line > 0) {
    throw Error(ErrorCode::bad_model_file, file + ":" + std::to_string(read.doctype_line) +
                                               ": DOCTYPE declarations are not allowed in model files");
  }
  xmlNode* root = xmlDocGetRootElement(doc.get());
  if (root == nullptr || !named(root, "gp_model")) r.fail(root, "the root element must be <gp_model>");
  if (r.attribute(root, "format") != "gpmpc-gp/1") r.fail(root, "unsupported format '" + r.attribute(root, "format") + "' (expected gpmpc-gp/1)");
  Scaling scaling;
  try {
    scaling = parse_scaling(r.attribute(root, "scaling"));
  } catch (const Error& e) {
    r.fail(root, e.what());
  }
  std::optional<double> period;
  if (xmlHasProp(root, X("period")) != nullptr) {
    period = r.real(root, "period");
    if (!(*period > 0)) r.fail(root, "period: " + format_real(*period) + " s must be positive");
  }
  std::vector<std::string> inputs, targets;
  std::vector<double> in_off, in_scale, out_off, out_scale;
  std::vector<Hyperparameters> hyper;
  std::vector<GpModel::TrainingReport> reports;
  std::size_t reported = 0;  // targets with a <training> report
  std::vector<std::pair<xmlNode*, std::vector<double>>> linear_rows;  // per target, or none
  std::vector<double> X_values, Y_values, Z_values;
  long X_rows = -1, Y_rows = -1, Z_rows = -1;
  xmlNode* Z_node = nullptr;
  // kind: "full" (also when absent, as in files before sparse models) or "sparse".
  const bool sparse = xmlHasProp(root, X("kind")) != nullptr && r.attribute(root, "kind") == "sparse";
  if (xmlHasProp(root, X("kind")) != nullptr && !sparse && r.attribute(root, "kind") != "full") {
    r.fail(root, "kind=\"" + r.attribute(root, "kind") + "\": expected full or sparse");
  }
  // A row count: the project's unsigned parser, at most 10^7 rows (a GP of that many
  // points would need 800 TB for its kernel matrix; any real model is far below).
  auto rows_of = [&](xmlNode* n) {
    const std::string rows = r.attribute(n, "rows");
    const auto v = parse_unsigned(trim_xml_space(rows));
    if (!v || *v == 0 || *v > 10'000'000) {
      r.fail(n, "rows=\"" + rows + "\": expected a whole number of rows from 1 to 10000000");
    }
    return static_cast<long>(*v);
  };
  xmlNode* X_node = nullptr;
  GpModel::TrainingOptionList training_options;
  bool has_training_options = false;
  for (xmlNode* n = root->children; n != nullptr; n = n->next) {
    if (named(n, "trained_with")) {
      if (has_training_options) r.fail(n, "a model has one <trained_with> at most");
      has_training_options = true;
      for (xmlAttr* a = n->properties; a != nullptr; a = a->next) {
        const std::string name = reinterpret_cast<const char*>(a->name);
        training_options.emplace_back(name, r.attribute(n, name.c_str()));
      }
    } else if (named(n, "input")) {
      inputs.push_back(r.attribute(n, "name"));
      in_off.push_back(r.real(n, "offset"));
      in_scale.push_back(r.real(n, "scale"));
    } else if (named(n, "target")) {
      targets.push_back(r.attribute(n, "name"));
      out_off.push_back(r.real(n, "offset"));
      out_scale.push_back(r.real(n, "scale"));
      Hyperparameters h;
      h.log_signal_std = r.real(n, "log_signal_std");
      h.log_noise_std = r.real(n, "log_noise_std");
      for (xmlNode* c = n->children; c != nullptr; c = c->next) {
        if (named(c, "log_lengthscale")) {
          const auto v = r.numbers(c);
          h.log_lengthscale = Eigen::Map<const Vector>(v.data(), static_cast<Eigen::Index>(v.size()));
        } else if (named(c, "linear_mean")) {
          if (linear_rows.size() != hyper.size()) {
            r.fail(c, "<linear_mean> in target '" + targets.back() + "': either every <target> has one <linear_mean> or none has");
          }
          linear_rows.emplace_back(c, r.numbers(c));
        } else if (named(c, "training")) {
          if (reports.size() > hyper.size()) r.fail(c, "a <target> has one <training> report at most");
          reports.resize(hyper.size());  // placeholders for targets without one: refused below
          reports.push_back(read_report(r, c));
          ++reported;
        }
      }
      hyper.push_back(std::move(h));
    } else if (named(n, "training_inputs")) {
      X_node = n;
      X_rows = rows_of(n);
      X_values = r.numbers(n);
    } else if (named(n, "training_targets")) {
      Y_rows = rows_of(n);
      Y_values = r.numbers(n);
    } else if (named(n, "inducing_inputs")) {
      if (!sparse) r.fail(n, "<inducing_inputs> in a model whose kind is not sparse");
      Z_node = n;
      Z_rows = rows_of(n);
      Z_values = r.numbers(n);
    }
  }
  const auto D = static_cast<long>(inputs.size()), E = static_cast<long>(targets.size());
  if (D == 0 || E == 0) r.fail(root, "a model needs at least one <input> and one <target>");
  for (std::size_t a = 0; a < hyper.size(); ++a) {
    if (hyper[a].log_lengthscale.size() != D) {
      r.fail(root, "target '" + targets[a] + "' has " + std::to_string(hyper[a].log_lengthscale.size()) +
                       " lengthscales for " + std::to_string(D) + " inputs");
    }
  }
  if (X_rows <= 0 || static_cast<long>(X_values.size()) != X_rows * D) {
    r.fail(X_node != nullptr ? X_node : root, "<training_inputs> must hold rows x " + std::to_string(D) + " values");
  }
  if (Y_rows != X_rows || static_cast<long>(Y_values.size()) != Y_rows * E) {
    r.fail(root, "<training_targets> must hold " + std::to_string(X_rows) + " x " + std::to_string(E) + " values");
  }
  if (reported != 0 && reported != hyper.size()) r.fail(root, "either every <target> or none has a <training> report");
  if (!linear_rows.empty() && linear_rows.size() != hyper.size()) {
    r.fail(root, "either every <target> has one <linear_mean> or none has");
  }
  std::optional<Matrix> linear_mean;
  if (!linear_rows.empty()) {
    linear_mean.emplace(E, D);
    for (long a = 0; a < E; ++a) {
      const auto& [node, w] = linear_rows[static_cast<std::size_t>(a)];
      if (static_cast<long>(w.size()) != D) {
        r.fail(node, "<linear_mean> of target '" + targets[static_cast<std::size_t>(a)] + "' holds " +
                         std::to_string(w.size()) + " coefficients; expected one per input (" + std::to_string(D) + ")");
      }
      linear_mean->row(a) = Eigen::Map<const Vector>(w.data(), D).transpose();
    }
  }
  if (sparse && Z_node == nullptr) r.fail(root, "a sparse model needs its <inducing_inputs>");
  if (sparse && static_cast<long>(Z_values.size()) != Z_rows * D) {
    r.fail(Z_node, "<inducing_inputs rows=\"" + std::to_string(Z_rows) + "\"> must hold " + std::to_string(Z_rows) + " x " +
                       std::to_string(D) + " values (one per input); it holds " + std::to_string(Z_values.size()));
  }
  if (sparse && Z_rows > X_rows) {
    r.fail(Z_node, "<inducing_inputs>: " + std::to_string(Z_rows) + " inducing points for " + std::to_string(X_rows) +
                       " training points; expected at most as many");
  }
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Matrix Xm = Eigen::Map<const RowMajor>(X_values.data(), X_rows, D);
  Matrix Ym = Eigen::Map<const RowMajor>(Y_values.data(), Y_rows, E);
  std::optional<Matrix> Zm;
  if (sparse) Zm = Matrix(Eigen::Map<const RowMajor>(Z_values.data(), Z_rows, D));
  GpModel model = assemble_model({std::move(inputs), std::move(targets), scaling, std::move(in_off), std::move(in_scale),
                                  std::move(out_off), std::move(out_scale), std::move(Xm), std::move(Ym), std::move(hyper),
                                  period, std::move(Zm), std::move(linear_mean)},
                                 file);
  model.set_training_reports(std::move(reports));
  model.set_training_options(std::move(training_options));
  return model;
}

}  // namespace

GpModel read_model(const std::filesystem::path& path) { return parse_model_xml(read_model_bytes(path), path.string()); }

GpModel read_model_file(const std::filesystem::path& path) {
  const std::string text = read_model_bytes(path);
  return is_model_text(text) ? parse_model_text(text, path.string()) : parse_model_xml(text, path.string());
}

}  // namespace gpmpc::gp
