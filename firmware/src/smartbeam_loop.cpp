// smartbeam-loop: the native fixed-rate closed loop of the built-in case (software in the loop).
//
//   smartbeam-loop --controller LQG-x|LQG-y|CGVF|CAVF|open --scenario initial|white-noise
//                  [--seed N] [--duration S] [--out FILE.csv] [--scalar double|float]
//                  [--delay-samples N] [--adc-bits B [--adc-range V]] [--dac-bits B [--dac-range V]]
//
// Picks the generated header for (controller, scenario), runs the contract's loop (GENERATED_HEADERS.md) on the
// block-diagonal truth plant, and prints a one-line JSON summary. initial: from sb_plant_x0_initial, no force
// (the first sample sees the released holding force INITIAL_FORCE_N through D); white-noise: from rest, tip force
// NOISE_STD_N * g_{floor(k / HOLD)} for the seed. The rig's effects (rig.hpp, all off by default): a computation
// delay of N samples, an ADC on the sensor and a DAC on the actuator (bits; range default Y_MAX / U_MAX). With --out, writes the
// record as CSV (t_s,tip_m,sensor_v,control_v,fault; %.17g), to a temporary file renamed into place at the end,
// so a failed run never leaves a half file. The temporary is .<name>.tmp.<pid>.XXXXXX beside the target, made by
// mkstemp (O_CREAT|O_EXCL: a name nobody can predict, never through a link). The target must be a regular file
// or absent: a link, a device, a FIFO or a folder is refused (it would be replaced by a regular file); --out -
// writes the CSV to stdout (the summary then goes to stderr). Temporaries of this naming (and the older
// <name>.tmp.<pid>) whose process no longer runs are removed at the next run into the same folder.
//
// Summary: tip_std_mm and voltage_std_v are population standard deviations (ddof = 0) over the whole record for
// the initial field and over the record after its first tenth (k >= floor(n / 10)) for white noise;
// peak_voltage_v is max |u| over the whole record; settling_5pct_s (initial field only) is the last time at which
// |tip| > 5 % of |tip(0)|, 0 if never, and null with settling_5pct_reason when it cannot be read off the record:
// |tip| has not stayed inside the band for a whole period of the plant's slowest mode (1 / min sb_plant_freq_hz)
// before the record's end (the record is too short: a record ending near a zero crossing of an undecayed
// oscillation is not "settled"), as the study's smartbeam.control.metrics.settling_time; or tip(0) = 0.
// Exit codes: 0 ok, 1 run/I/O failure (a record that will not fit on its file system is refused before the run; a
// full disk or the file-size limit is one line), 2 bad arguments, 128 + N when ended by signal N (every signal
// whose default ends the process and that can be caught: INT, TERM, HUP, QUIT, USR1, USR2, ALRM, VTALRM, PROF,
// PIPE, XCPU; the partial CSV is removed first); SIGXFSZ (the file-size limit) is exit 1 with its message.
//
// The loop runs in blocks into fixed buffers; the CSV and the statistics are done between blocks, never inside
// the control path.
#ifndef SMARTBEAM_LOOP_VERSION
#define SMARTBEAM_LOOP_VERSION "unknown"  // set by firmware/CMakeLists.txt to the project version
#endif
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <csignal>

#include <dirent.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include "smartbeam/builtin.hpp"

namespace sb = smartbeam;
namespace bi = smartbeam::builtin;

namespace {

constexpr int kBad = 2;
constexpr double kMaxDurationS = 86400.0;
// The longest CSV row: four %.17g numbers of at most 23 characters ("-1.2345678901234567e-05"), four commas, a
// one-digit fault code and the newline. The record's size is bounded by this times its rows.
constexpr double kMaxRowBytes = 4 * 23 + 4 + 1 + 1;

// Set by the signal handler, polled between blocks: the loop stops, the partial CSV is removed, and the process
// ends with 128 + the signal, as it would have without the handler.
volatile std::sig_atomic_t g_signal = 0;
extern "C" void on_signal(int sig) { g_signal = sig; }

// Every signal whose default action ends the process and that can be caught (SIGKILL and SIGSTOP cannot; the
// next run sweeps what a SIGKILL leaves). The fault signals (SEGV, BUS, FPE, ILL) are not handled: after them
// nothing can be trusted, and the sweep removes their leftovers too.
constexpr int kCaught[] = {SIGINT,  SIGTERM,   SIGHUP,  SIGQUIT, SIGUSR1, SIGUSR2,
                           SIGALRM, SIGVTALRM, SIGPROF, SIGPIPE, SIGXCPU, SIGXFSZ};

void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a blocked write returns, and the block loop sees the flag
  for (int sig : kCaught) sigaction(sig, &sa, nullptr);
}

// The file name of a path (after its last slash).
std::string base_of(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

bool pid_gone(const std::string& digits) {
  if (digits.empty() || digits.size() > 9) return false;
  for (char c : digits)
    if (c < '0' || c > '9') return false;
  const long pid = std::strtol(digits.c_str(), nullptr, 10);
  if (pid <= 0 || pid == static_cast<long>(getpid())) return false;
  return kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

// Remove the temporaries of earlier runs onto the same target whose process is gone (a kill -9 leaves one):
// .<name>.tmp.<pid>.XXXXXX (this version) and <name>.tmp.<pid> (earlier versions); regular files only.
void sweep_stale(const std::string& dir, const std::string& name) {
  DIR* d = opendir(dir.c_str());
  if (!d) return;
  const std::string now = "." + name + ".tmp.", old = name + ".tmp.";
  while (const dirent* e = readdir(d)) {
    const std::string f = e->d_name;
    std::string digits;
    if (f.compare(0, now.size(), now) == 0) {
      const std::string rest = f.substr(now.size());
      const std::size_t dot = rest.find('.');
      if (dot == std::string::npos || rest.size() - dot - 1 != 6) continue;
      digits = rest.substr(0, dot);
    } else if (f.compare(0, old.size(), old) == 0) {
      digits = f.substr(old.size());
    } else {
      continue;
    }
    if (!pid_gone(digits)) continue;
    const std::string p = dir + "/" + f;
    struct stat st {};
    if (lstat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode)) unlink(p.c_str());
  }
  closedir(d);
}

// Why ``path`` may not be replaced by the record, or nullptr: absent or a regular file only.
const char* refuse_target(const std::string& path) {
  struct stat st {};
  if (lstat(path.c_str(), &st) != 0) return errno == ENOENT ? nullptr : std::strerror(errno);
  if (S_ISLNK(st.st_mode)) return "is a symbolic link (give the file it names, or --out - for stdout)";
  if (S_ISDIR(st.st_mode)) return "is a folder";
  if (!S_ISREG(st.st_mode))
    return "is not a regular file (a device, a FIFO or a socket would be replaced by a regular file; --out - "
           "writes the record to stdout)";
  return nullptr;
}

// The folder of a path ("." for a bare file name), for the free-space check.
std::string folder_of(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

const char kUsage[] =
    "usage: smartbeam-loop --controller NAME --scenario initial|white-noise [--seed N] [--duration S]\n"
    "                      [--out FILE.csv] [--scalar double|float] [--delay-samples N]\n"
    "                      [--adc-bits B [--adc-range V]] [--dac-bits B [--dac-range V]]\n"
    "       smartbeam-loop --version | --help\n"
    "  --controller  LQG-x, LQG-y, CGVF, CAVF or open (lqg_x, lqg_y, cgvf, cavf also accepted)\n"
    "  --scenario    initial (released from the initial field, no force) or white-noise (tip force from rest)\n"
    "  --seed        white-noise seed, an unsigned 64-bit integer (default 1)\n"
    "  --duration    record length in s, > 0 and <= 86400 (default 2)\n"
    "  --out         write the record as CSV (t_s,tip_m,sensor_v,control_v,fault) to a regular file, or to\n"
    "                stdout with --out - (the summary then goes to stderr)\n"
    "  --scalar      arithmetic of the controller and plant (default double)\n"
    "  --delay-samples  computation delay: the voltage from sample k is applied at k + N, 0 to 16 (default 0)\n"
    "  --adc-bits    sensor ADC, 2 to 24 bits, mid-tread, saturating (default: none)\n"
    "  --adc-range   ADC range +-V (default: the controller's Y_MAX)\n"
    "  --dac-bits    actuator DAC, 2 to 24 bits, mid-tread, saturating (default: none)\n"
    "  --dac-range   DAC range +-V (default: the controller's U_MAX)\n"
    "Prints a one-line JSON summary on stdout.\n";

struct Options {
  bi::Name name = bi::Name::open;
  bi::Scenario scenario = bi::Scenario::initial;
  std::uint64_t seed = 1;
  double duration_s = 2.0;
  std::string out;
  bool use_float = false;
  sb::LoopEffects effects;
};

int bad(const char* fmt, const char* a, const char* b = "") {
  std::fprintf(stderr, "smartbeam-loop: error: ");
  std::fprintf(stderr, fmt, a, b);
  std::fprintf(stderr, "\n%s", kUsage);
  return kBad;
}

bool parse_u64(const char* s, std::uint64_t* out) {
  if (*s < '0' || *s > '9') return false;  // no sign, no blanks, not empty
  errno = 0;
  char* end = nullptr;
  const unsigned long long v = std::strtoull(s, &end, 10);
  if (errno == ERANGE || *end != '\0') return false;
  *out = static_cast<std::uint64_t>(v);
  return true;
}

bool parse_double(const char* s, double* out) {
  if (*s == '\0') return false;
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (errno == ERANGE || *end != '\0') return false;
  *out = v;
  return true;
}

// Returns -1 on success, else the exit code (0 for --help).
int parse(int argc, char** argv, Options* o) {
  bool have_name = false, have_scenario = false;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "-h" || arg == "--help") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (arg == "--version") {  // the program's version and what its compiled-in headers were made from
      std::printf("smartbeam-loop %s (headers: smartbeam %s, input hash %s)\n", SMARTBEAM_LOOP_VERSION,
                  SB_GENERATED_GENERATOR_VERSION, SB_GENERATED_INPUT_HASH);
      return 0;
    }
    if (arg.compare(0, 2, "--") != 0) return bad("unexpected argument '%s'%s", argv[i]);
    std::string key = arg, value;
    bool inline_value = false;
    const std::size_t eq = arg.find('=');
    if (eq != std::string::npos) {
      key = arg.substr(0, eq);
      value = arg.substr(eq + 1);
      inline_value = true;
    }
    if (key != "--controller" && key != "--scenario" && key != "--seed" && key != "--duration" && key != "--out" &&
        key != "--scalar" && key != "--delay-samples" && key != "--adc-bits" && key != "--adc-range" &&
        key != "--dac-bits" && key != "--dac-range")
      return bad("unknown option '%s'%s", key.c_str());
    if (!inline_value) {
      if (i + 1 >= argc) return bad("option %s needs a value%s", key.c_str());
      value = argv[++i];
    }
    const char* v = value.c_str();
    if (key == "--controller") {
      if (!bi::parse_name(v, &o->name))
        return bad("--controller '%s' is not one of LQG-x, LQG-y, CGVF, CAVF, open%s", v);
      have_name = true;
    } else if (key == "--scenario") {
      if (!bi::parse_scenario(v, &o->scenario)) return bad("--scenario '%s' is not initial or white-noise%s", v);
      have_scenario = true;
    } else if (key == "--seed") {
      if (!parse_u64(v, &o->seed)) return bad("--seed '%s' is not an integer in [0, 2^64 - 1]%s", v);
    } else if (key == "--duration") {
      double d = 0;
      if (!parse_double(v, &d) || !std::isfinite(d) || !(d > 0.0) || d > kMaxDurationS)
        return bad("--duration '%s' is not a number of seconds in (0, 86400]%s", v);
      o->duration_s = d;
    } else if (key == "--out") {
      if (value.empty()) return bad("--out needs a file name%s%s", "");
      if (value != "-" && (value.back() == '/' || base_of(value) == "." || base_of(value) == ".."))
        return bad("--out '%s' names a folder, not a file%s", v);
      o->out = value;
    } else if (key == "--delay-samples" || key == "--adc-bits" || key == "--dac-bits") {
      std::uint64_t n = 0;
      const bool delay = key == "--delay-samples";
      const std::uint64_t lo = delay ? 0 : sb::kMinConverterBits;
      const std::uint64_t hi = delay ? sb::kMaxDelaySamples : sb::kMaxConverterBits;
      if (!parse_u64(v, &n) || n < lo || n > hi)
        return bad(delay ? "%s '%s' is not an integer from 0 to 16 (the delay line's capacity)"
                         : "%s '%s' is not an integer from 2 to 24",
                   key.c_str(), v);
      (delay ? o->effects.delay_samples : key == "--adc-bits" ? o->effects.adc_bits : o->effects.dac_bits) =
          static_cast<int>(n);
    } else if (key == "--adc-range" || key == "--dac-range") {
      double r = 0;
      if (!parse_double(v, &r) || !std::isfinite(r) || !(r > 0.0))
        return bad("%s '%s' is not a number of volts > 0", key.c_str(), v);
      (key == "--adc-range" ? o->effects.adc_range_v : o->effects.dac_range_v) = r;
    } else if (key == "--scalar") {
      if (value == "double" || value == "float64") {
        o->use_float = false;
      } else if (value == "float" || value == "float32") {
        o->use_float = true;
      } else {
        return bad("--scalar '%s' is not double or float%s", v);
      }
    }
  }
  if (!have_name) return bad("--controller is required%s%s", "");
  if (!have_scenario) return bad("--scenario is required%s%s", "");
  if (o->effects.adc_range_v != 0.0 && o->effects.adc_bits == 0) return bad("--adc-range needs --adc-bits%s%s", "");
  if (o->effects.dac_range_v != 0.0 && o->effects.dac_bits == 0) return bad("--dac-range needs --dac-bits%s%s", "");
  return -1;
}

// Running mean and variance (Welford), for the standard deviations over a record of any length.
struct Stat {
  double n = 0, mean = 0, m2 = 0;
  void add(double x) {
    n += 1;
    const double d = x - mean;
    mean += d / n;
    m2 += d * (x - mean);
  }
  double std_pop() const { return n > 0 ? std::sqrt(m2 / n) : 0.0; }
};

void json_number(std::string* s, const char* key, double v) {
  char buf[64];
  if (std::isfinite(v)) {
    std::snprintf(buf, sizeof buf, ",\"%s\":%.17g", key, v);
  } else {
    std::snprintf(buf, sizeof buf, ",\"%s\":null", key);
  }
  *s += buf;
}

template <class Tag, class Scalar>
int run(const Options& o) {
  using Ctrl = bi::ControllerOf<Tag, Scalar>;
  const sb::PlantSpec ps = bi::PlantData::spec();
  const double rate = ps.rate_hz;
  if (std::abs(Ctrl::rate_hz() - rate) > 1e-9 * rate) {
    std::fprintf(stderr, "smartbeam-loop: error: the %s controller runs at %.17g Hz but the plant at %.17g Hz\n",
                 bi::name_label(o.name), Ctrl::rate_hz(), rate);
    return 1;
  }
  const double n_real = std::round(o.duration_s * rate);
  if (n_real < 1) {
    std::fprintf(stderr, "smartbeam-loop: error: --duration %.17g s is shorter than one sample (%.17g s)\n",
                 o.duration_s, ps.ts_s);
    return kBad;
  }
  const sb::StepIndex n = static_cast<sb::StepIndex>(n_real);
  const bool white = o.scenario == bi::Scenario::white_noise;
  const sb::StepIndex k_stats = white ? n / 10 : 0;  // white noise: skip the first tenth (start from rest)

  auto ctrl = Ctrl::make();
  bi::ScenarioConfig<Scalar> cfg;
  cfg.scenario = o.scenario;
  cfg.seed = o.seed;
  cfg.effects = o.effects;
  const sb::LoopEffects fx = bi::scenario_effects(ctrl, o.effects);
  if (const char* e = fx.error()) {  // only the open loop's missing converter range gets here
    std::fprintf(stderr, "smartbeam-loop: error: %s\n", e);
    return kBad;
  }

  std::FILE* csv = nullptr;
  std::string tmp;
  const bool to_stdout = o.out == "-";
  std::FILE* summary_to = to_stdout ? stderr : stdout;
  if (to_stdout) {
    csv = stdout;
    std::setvbuf(csv, nullptr, _IOFBF, 1 << 16);
    std::fputs("t_s,tip_m,sensor_v,control_v,fault\n", csv);
  } else if (!o.out.empty()) {
    if (const char* why = refuse_target(o.out)) {
      std::fprintf(stderr, "smartbeam-loop: error: --out %s %s\n", o.out.c_str(), why);
      return kBad;
    }
    // Refuse, before the run, a record its file system cannot hold (the bound is the longest row's size).
    const double need = 64.0 + kMaxRowBytes * static_cast<double>(n);
    struct statvfs fs {};
    const std::string dir = folder_of(o.out);
    if (statvfs(dir.c_str(), &fs) == 0) {
      const double avail = static_cast<double>(fs.f_bavail) * static_cast<double>(fs.f_frsize);
      if (need > avail) {
        std::fprintf(stderr,
                     "smartbeam-loop: error: the record of %.17g s (%lld samples) needs up to %.3g GB (%.0f bytes per "
                     "row) but %s has %.3g GB free; shorten --duration or write elsewhere\n",
                     o.duration_s, static_cast<long long>(n), need / 1e9, kMaxRowBytes, dir.c_str(), avail / 1e9);
        return 1;
      }
    }
    sweep_stale(dir, base_of(o.out));
    tmp = (dir == "." && o.out.find('/') == std::string::npos ? std::string() : dir + "/") + "." + base_of(o.out) +
          ".tmp." + std::to_string(static_cast<long>(getpid())) + ".XXXXXX";
    const int fd = mkstemp(&tmp[0]);  // O_CREAT|O_EXCL, mode 0600: never an existing file, never a link
    if (fd < 0) {
      std::fprintf(stderr, "smartbeam-loop: error: cannot write %s: %s\n", o.out.c_str(), std::strerror(errno));
      return 1;
    }
    const mode_t mask = umask(0);
    umask(mask);
    fchmod(fd, 0666 & ~mask);  // the mode an ordinary new file would have
    csv = fdopen(fd, "w");
    if (!csv) {
      std::fprintf(stderr, "smartbeam-loop: error: cannot write %s: %s\n", o.out.c_str(), std::strerror(errno));
      close(fd);
      unlink(tmp.c_str());
      return 1;
    }
    std::setvbuf(csv, nullptr, _IOFBF, 1 << 16);
    std::fputs("t_s,tip_m,sensor_v,control_v,fault\n", csv);
  }

  constexpr int kBlock = 4096;
  static double t[kBlock];
  static Scalar tip[kBlock], sensor[kBlock], u[kBlock];
  static std::uint8_t fault[kBlock];
  sb::LoopBuffers<Scalar> b;
  b.t_s = t;
  b.tip_m = tip;
  b.sensor_v = sensor;
  b.u_v = u;
  b.fault = fault;

  Stat tip_stat, u_stat;
  double peak_u = 0, tip0 = 0, settling = 0, t_end = 0;
  bool ever_over = false;  // |tip| > 5 % of |tip(0)| at some sample; settling is the last such time
  int last_fault = 0;
  sb::StepIndex k0 = 0;
  bool io_ok = true;
  bi::with_scenario_loop(ctrl, cfg, [&](auto& loop) {
    while (k0 < n && g_signal == 0) {
      const int m = static_cast<int>(n - k0 < kBlock ? n - k0 : kBlock);
      loop.run_into(m, b);  // the control path: fixed buffers, nothing else
      for (int i = 0; i < m; ++i) {
        const sb::StepIndex k = k0 + i;
        const double tp = static_cast<double>(tip[i]), uv = static_cast<double>(u[i]);
        if (k == 0) tip0 = tp;
        if (std::abs(tp) > 0.05 * std::abs(tip0)) {
          settling = t[i];
          ever_over = true;
        }
        t_end = t[i];
        if (k >= k_stats) {
          tip_stat.add(tp);
          u_stat.add(uv);
        }
        if (std::abs(uv) > peak_u) peak_u = std::abs(uv);
        last_fault = fault[i];
        if (csv && std::fprintf(csv, "%.17g,%.17g,%.17g,%.17g,%d\n", t[i], tp, static_cast<double>(sensor[i]), uv,
                                static_cast<int>(fault[i])) < 0)
          io_ok = false;
      }
      k0 += m;
    }
  });
  if (g_signal != 0) {
    const bool removed = csv && !to_stdout;
    if (removed) {
      std::fclose(csv);
      std::remove(tmp.c_str());
    }
    if (g_signal == SIGXFSZ) {  // the file-size limit (ulimit -f): an I/O failure, said as such
      std::fprintf(stderr, "smartbeam-loop: error: writing %s failed: the file-size limit (ulimit -f) was reached "
                   "at step %lld of %lld%s\n", o.out.c_str(), static_cast<long long>(k0), static_cast<long long>(n),
                   removed ? "; the partial record was removed" : "");
      return 1;
    }
    std::fprintf(stderr, "smartbeam-loop: ended by signal %d at step %lld of %lld%s\n", static_cast<int>(g_signal),
                 static_cast<long long>(k0), static_cast<long long>(n), removed ? "; the partial record was removed" : "");
    return 128 + static_cast<int>(g_signal);
  }

  if (csv) {
    int err = 0;
    if (std::fflush(csv) != 0 || std::ferror(csv) || !io_ok) err = errno ? errno : EIO;
    if (!to_stdout) {
      if (std::fclose(csv) != 0 && !err) err = errno ? errno : EIO;
      // Checked again: the target may have been replaced by a link or a device while the loop ran.
      const char* why = err ? nullptr : refuse_target(o.out);
      if (!err && !why && std::rename(tmp.c_str(), o.out.c_str()) != 0) err = errno;
      if (err || why) {
        std::fprintf(stderr, "smartbeam-loop: error: writing %s failed: %s\n", o.out.c_str(),
                     why ? why : std::strerror(err));
        std::remove(tmp.c_str());
        return 1;
      }
    } else if (err) {
      std::fprintf(stderr, "smartbeam-loop: error: writing the record to stdout failed: %s\n", std::strerror(err));
      return 1;
    }
  }

  std::string s = "{\"controller\":\"";
  s += bi::name_label(o.name);
  s += "\",\"scenario\":\"";
  s += bi::scenario_label(o.scenario);
  s += "\",\"seed\":" + std::to_string(static_cast<unsigned long long>(o.seed));
  json_number(&s, "duration_s", o.duration_s);
  json_number(&s, "rate_hz", rate);
  s += ",\"n_steps\":" + std::to_string(static_cast<long long>(n));
  s += std::string(",\"scalar\":\"") + (o.use_float ? "float" : "double") + "\"";
  s += ",\"delay_samples\":" + std::to_string(fx.delay_samples);
  s += ",\"adc_bits\":" + std::to_string(fx.adc_bits);
  json_number(&s, "adc_range_v", fx.adc_range_v);
  s += ",\"dac_bits\":" + std::to_string(fx.dac_bits);
  json_number(&s, "dac_range_v", fx.dac_range_v);
  json_number(&s, "tip_std_mm", 1e3 * tip_stat.std_pop());
  json_number(&s, "voltage_std_v", u_stat.std_pop());
  json_number(&s, "peak_voltage_v", peak_u);
  if (!white) {
    // As the study's settling time: settled only when |tip| has stayed inside the band for a whole period of
    // the slowest mode before the record's end (its envelope, not a zero crossing, is inside).
    double f_min = 0;
    for (int i = 0; i < ps.n_modes; ++i)
      if (ps.freq_hz[i] > 0 && (f_min == 0 || ps.freq_hz[i] < f_min)) f_min = ps.freq_hz[i];
    const double quiet_s = f_min > 0 ? 1.0 / f_min : 0.0;
    const double last = ever_over ? settling : 0.0;
    const char* reason = nullptr;
    if (tip0 == 0.0) {
      reason = "no initial tip displacement: a fraction of it is no threshold";
    } else if (t_end - last < quiet_s || (ever_over && settling >= t_end)) {
      reason = "not settled within the record: |tip| has not stayed below 5 % of its initial value for a period of "
               "the slowest mode before the record's end";
    }
    if (reason) {
      s += ",\"settling_5pct_s\":null,\"settling_5pct_reason\":\"";
      s += reason;
      s += "\"";
    } else {
      json_number(&s, "settling_5pct_s", settling);
    }
  }
  s += ",\"fault\":" + std::to_string(last_fault);
  s += "}\n";
  std::fputs(s.c_str(), summary_to);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  const int rc = parse(argc, argv, &o);
  if (rc >= 0) return rc;
  install_signal_handlers();
  return bi::visit_controller(o.name, o.scenario, [&](auto tag) {
    using Tag = decltype(tag);
    return o.use_float ? run<Tag, float>(o) : run<Tag, double>(o);
  });
}
