#include "controllers/gp/model_text.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "components/error.hpp"
#include "components/input_file.hpp"
#include "components/variable.hpp"

namespace gpmpc::gp {

namespace {

void append_name(std::string& out, const std::string& name, const char* what) {
  require(!name.empty() && name.find_first_of(" \t\r\n") == std::string::npos, ErrorCode::bad_argument,
          std::string(what) + " name '" + name + "' cannot be written to a text model (empty or with white space)");
  out += name;
}

/// Splits one line into its space-separated fields (runs of spaces or tabs).
std::vector<std::string_view> fields(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t at = 0;
  while (at < line.size()) {
    const auto start = line.find_first_not_of(" \t", at);
    if (start == std::string_view::npos) break;
    const auto end = line.find_first_of(" \t", start);
    out.push_back(line.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start));
    at = end == std::string_view::npos ? line.size() : end;
  }
  return out;
}

class Parser {
 public:
  Parser(std::string_view text, std::string source) : text_(text), source_(std::move(source)) {}

  /// The next non-blank, non-comment line's fields; empty at the end.
  std::vector<std::string_view> next() {
    while (!text_.empty()) {
      const auto end = text_.find('\n');
      std::string_view line = text_.substr(0, end);
      text_ = end == std::string_view::npos ? std::string_view{} : text_.substr(end + 1);
      ++line_;
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      auto f = fields(line);
      if (f.empty() || f.front().front() == '#') continue;
      return f;
    }
    ++line_;
    return {};
  }
  [[noreturn]] void fail(const std::string& message) const {
    throw Error(ErrorCode::bad_model_file, source_ + ":" + std::to_string(line_) + ": " + message);
  }
  double real(std::string_view token, const std::string& what) const {
    const auto v = parse_value(ValueType::real, token);
    if (!v || !std::isfinite(std::get<double>(*v))) fail(what + ": '" + std::string(token) + "' is not a finite number");
    return std::get<double>(*v);
  }
  double positive(std::string_view token, const std::string& what) const {
    const double v = real(token, what);
    if (!(v > 0)) fail(what + ": " + std::string(token) + " must be positive");
    return v;
  }
  long count(std::string_view token, const std::string& what) const {
    const auto v = parse_value(ValueType::integer, token);
    if (!v || std::get<std::int32_t>(*v) < 1 || std::get<std::int32_t>(*v) > 100'000'000) {
      fail(what + ": '" + std::string(token) + "' is not a whole number in [1, 100000000]");
    }
    return std::get<std::int32_t>(*v);
  }

 private:
  std::string_view text_;
  std::string source_;
  int line_ = 0;
};

}  // namespace

bool is_model_text(std::string_view text) noexcept {
  if (text.substr(0, kModelTextHeader.size()) != kModelTextHeader) return false;
  const auto rest = text.substr(kModelTextHeader.size());
  return rest.empty() || rest.front() == '\n' || rest.front() == '\r' || rest.front() == ' ';
}

std::string model_text(const GpModel& model) {
  std::string out(kModelTextHeader);
  out += "\nscaling ";
  out += to_string(model.scaling());
  out += '\n';
  if (model.sample_period()) {
    out += "period ";
    append_real(out, *model.sample_period());
    out += '\n';
  }
  for (std::size_t j = 0; j < model.input_names().size(); ++j) {
    const auto i = static_cast<Eigen::Index>(j);
    out += "input ";
    append_name(out, model.input_names()[j], "input");
    for (const double v : {model.input_scaling().offset(i), model.input_scaling().scale(i)}) {
      out += ' ';
      append_real(out, v);
    }
    out += '\n';
  }
  for (std::size_t a = 0; a < model.target_names().size(); ++a) {
    const auto i = static_cast<Eigen::Index>(a);
    const auto& h = model.gps()[a].hyperparameters();
    out += "target ";
    append_name(out, model.target_names()[a], "target");
    for (const double v : {model.target_scaling().offset(i), model.target_scaling().scale(i), h.log_signal_std,
                           h.log_noise_std}) {
      out += ' ';
      append_real(out, v);
    }
    for (Eigen::Index d = 0; d < h.log_lengthscale.size(); ++d) {
      out += ' ';
      append_real(out, h.log_lengthscale(d));
    }
    out += '\n';
  }
  if (const auto& W = model.linear_mean()) {
    for (Eigen::Index a = 0; a < W->rows(); ++a) {
      out += "linear_mean ";
      append_name(out, model.target_names()[static_cast<std::size_t>(a)], "target");
      for (Eigen::Index d = 0; d < W->cols(); ++d) {
        out += ' ';
        append_real(out, (*W)(a, d));
      }
      out += '\n';
    }
  }
  const auto& X = model.training_inputs();
  const auto& Y = model.training_targets();
  out += "rows " + std::to_string(X.rows()) + "\n";
  for (Eigen::Index r = 0; r < X.rows(); ++r) {
    for (Eigen::Index c = 0; c < X.cols(); ++c) {
      if (c != 0) out += ' ';
      append_real(out, X(r, c));
    }
    for (Eigen::Index c = 0; c < Y.cols(); ++c) {
      out += ' ';
      append_real(out, Y(r, c));
    }
    out += '\n';
  }
  if (const auto& Z = model.inducing_inputs()) {
    out += "inducing " + std::to_string(Z->rows()) + "\n";
    for (Eigen::Index r = 0; r < Z->rows(); ++r) {
      for (Eigen::Index c = 0; c < Z->cols(); ++c) {
        if (c != 0) out += ' ';
        append_real(out, (*Z)(r, c));
      }
      out += '\n';
    }
  }
  return out;
}

GpModel parse_model_text(std::string_view text, const std::string& source) {
  Parser p(text, source);
  auto f = p.next();
  if (f.size() != 1 || f[0] != kModelTextHeader) {
    p.fail("expected the header line '" + std::string(kModelTextHeader) + "'");
  }
  f = p.next();
  if (f.size() != 2 || f[0] != "scaling") p.fail("expected 'scaling none|standard|minmax'");
  Scaling scaling{};
  try {
    scaling = parse_scaling(f[1]);
  } catch (const Error& e) {
    p.fail(e.what());
  }
  f = p.next();
  std::optional<double> period;
  if (!f.empty() && f[0] == "period") {
    if (f.size() != 2) p.fail("expected 'period SECONDS'");
    period = p.real(f[1], "period");
    if (!(*period > 0)) p.fail("period: " + format_real(*period) + " s must be positive");
    f = p.next();
  }
  std::vector<std::string> inputs, targets;
  std::vector<double> in_off, in_scale, out_off, out_scale;
  for (; !f.empty() && f[0] == "input"; f = p.next()) {
    if (f.size() != 4) p.fail("expected 'input NAME OFFSET SCALE'");
    inputs.emplace_back(f[1]);
    in_off.push_back(p.real(f[2], "input " + inputs.back() + " offset"));
    in_scale.push_back(p.positive(f[3], "input " + inputs.back() + " scale"));
  }
  if (inputs.empty()) p.fail("expected at least one 'input' line");
  const auto D = static_cast<Eigen::Index>(inputs.size());
  std::vector<Hyperparameters> hyper;
  for (; !f.empty() && f[0] == "target"; f = p.next()) {
    if (f.size() != 6 + inputs.size()) {
      p.fail("expected 'target NAME OFFSET SCALE LOG_SIGNAL_STD LOG_NOISE_STD' and " + std::to_string(D) +
             " log lengthscales (" + std::to_string(f.size()) + " fields)");
    }
    targets.emplace_back(f[1]);
    const std::string what = "target " + targets.back();
    out_off.push_back(p.real(f[2], what + " offset"));
    out_scale.push_back(p.positive(f[3], what + " scale"));
    Hyperparameters h;
    h.log_signal_std = p.real(f[4], what + " log_signal_std");
    h.log_noise_std = p.real(f[5], what + " log_noise_std");
    h.log_lengthscale.resize(D);
    for (Eigen::Index d = 0; d < D; ++d) h.log_lengthscale(d) = p.real(f[6 + d], what + " log lengthscale");
    hyper.push_back(std::move(h));
  }
  if (targets.empty()) p.fail("expected at least one 'target' line");
  const auto E = static_cast<Eigen::Index>(targets.size());
  std::optional<Matrix> linear_mean;
  if (!f.empty() && f[0] == "linear_mean") {
    linear_mean.emplace(E, D);
    for (Eigen::Index a = 0; a < E; ++a, f = p.next()) {
      const auto& name = targets[static_cast<std::size_t>(a)];
      if (f.empty() || f[0] != "linear_mean" || f.size() != 2 + static_cast<std::size_t>(D) || f[1] != name) {
        p.fail("expected 'linear_mean " + name + "' and " + std::to_string(D) +
               " coefficients (one line per target, in the targets' order)");
      }
      for (Eigen::Index d = 0; d < D; ++d) (*linear_mean)(a, d) = p.real(f[2 + d], "linear_mean " + name);
    }
  }
  if (f.size() != 2 || f[0] != "rows") p.fail("expected 'rows N'");
  const long n = p.count(f[1], "rows");
  Matrix X(n, D), Y(n, E);
  for (long r = 0; r < n; ++r) {
    f = p.next();
    if (f.size() != static_cast<std::size_t>(D + E)) {
      p.fail("training row " + std::to_string(r + 1) + " of " + std::to_string(n) + ": expected " +
             std::to_string(D + E) + " values, found " + std::to_string(f.size()));
    }
    for (Eigen::Index c = 0; c < D; ++c) X(r, c) = p.real(f[c], "training input");
    for (Eigen::Index c = 0; c < E; ++c) Y(r, c) = p.real(f[D + c], "training target");
  }
  std::optional<Matrix> inducing;
  f = p.next();
  if (!f.empty() && f[0] == "inducing") {
    if (f.size() != 2) p.fail("expected 'inducing M'");
    const long m = p.count(f[1], "inducing");
    if (m > n) p.fail("inducing " + std::to_string(m) + ": more inducing points than the " + std::to_string(n) + " training rows");
    inducing.emplace(m, D);
    for (long r = 0; r < m; ++r) {
      f = p.next();
      if (f.size() != static_cast<std::size_t>(D)) {
        p.fail("inducing row " + std::to_string(r + 1) + " of " + std::to_string(m) + ": expected " + std::to_string(D) +
               " values (one per input), found " + std::to_string(f.size()));
      }
      for (Eigen::Index c = 0; c < D; ++c) (*inducing)(r, c) = p.real(f[c], "inducing input");
    }
    f = p.next();
  }
  if (!f.empty()) p.fail("unexpected content after the " + std::to_string(n) + " training rows");
  return assemble_model({std::move(inputs), std::move(targets), scaling, std::move(in_off), std::move(in_scale),
                         std::move(out_off), std::move(out_scale), std::move(X), std::move(Y), std::move(hyper), period,
                         std::move(inducing), std::move(linear_mean)},
                        source);
}

GpModel assemble_model(ModelParts parts, const std::string& source) {
  auto vec = [](const std::vector<double>& v) {
    return Vector(Eigen::Map<const Vector>(v.data(), static_cast<Eigen::Index>(v.size())));
  };
  try {
    GpModel model(std::move(parts.inputs), std::move(parts.targets), parts.scaling,
                  {vec(parts.input_offset), vec(parts.input_scale)}, {vec(parts.target_offset), vec(parts.target_scale)},
                  std::move(parts.X), std::move(parts.Y), std::move(parts.hyper), std::move(parts.inducing),
                  std::move(parts.linear_mean));
    model.set_sample_period(parts.period);
    return model;
  } catch (const Error& e) {
    throw Error(ErrorCode::bad_model_file, source + ": " + e.what());
  }
}

std::string read_model_bytes(const std::filesystem::path& path) {
  return read_input_file(path, "model file", kMaxModelBytes, ErrorCode::bad_model_file);
}

GpModel read_model_text(const std::filesystem::path& path) { return parse_model_text(read_model_bytes(path), path.string()); }

}  // namespace gpmpc::gp
