// pigstream-bench capacity / cost / offline (capacity.hpp). The driver talks to the
// programs over loopback as a bridge and subscribers do: UDP marker datagrams in, TCP
// kinematics lines out.
#include "capacity.hpp"

#include "harness.hpp"
#include "pigstream/clients/c3d_file.hpp"
#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/messages.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace pigstream::bench {
namespace {

// CPU seconds of every thread of `pid`: the sum of /proc/PID/task/*/schedstat's time on a
// CPU (nanoseconds, so that a short step is not rounded to clock ticks); /proc/PID/stat's
// utime + stime when schedstat is absent.
double cpu_seconds_fine(pid_t pid) {
  const std::string tasks = "/proc/" + std::to_string(pid) + "/task";
  DIR* d = opendir(tasks.c_str());
  if (!d) return cpu_seconds(pid);
  double sum = 0;
  bool any = false;
  while (const dirent* e = readdir(d)) {
    if (e->d_name[0] == '.') continue;
    std::ifstream in(tasks + "/" + e->d_name + "/schedstat");
    unsigned long long ns = 0;
    if (in >> ns) {
      sum += static_cast<double>(ns) / 1e9;
      any = true;
    }
  }
  closedir(d);
  return any ? sum : cpu_seconds(pid);
}

// Receive-queue bytes and drops of the UDP sockets bound to `port` (/proc/net/udp).
struct UdpState {
  long queued = 0;
  long drops = 0;
};
UdpState udp_state(std::uint16_t port) {
  UdpState st;
  std::ifstream in("/proc/net/udp");
  std::string line;
  std::getline(in, line);  // header
  char want[8];
  std::snprintf(want, sizeof want, ":%04X", port);
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::string sl, local, remote, state, queues;
    if (!(f >> sl >> local >> remote >> state >> queues)) continue;
    if (local.size() < 5 || local.compare(local.size() - 5, 5, want) != 0) continue;
    const auto colon = queues.find(':');
    if (colon != std::string::npos)
      st.queued += std::strtol(queues.c_str() + colon + 1, nullptr, 16);
    std::string last;
    for (std::string w; f >> w;) last = w;
    st.drops += std::atol(last.c_str());
  }
  return st;
}

// The value of `pigstream_all_subjects_total{counter="frames_out"}` in the server's
// /metrics, or -1.
long server_frames_out(std::uint16_t http_port) {
  const int fd = connect_loopback(SOCK_STREAM, http_port);
  if (fd < 0) return -1;
  const std::string req = "GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
  if (send(fd, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
    close(fd);
    return -1;
  }
  std::string got;
  char buf[16384];
  for (ssize_t r; (r = recv(fd, buf, sizeof buf, 0)) > 0;)
    got.append(buf, static_cast<std::size_t>(r));
  close(fd);
  const std::string key = "pigstream_all_subjects_total{counter=\"frames_out\"} ";
  const auto at = got.find(key);
  return at == std::string::npos ? -1 : std::atol(got.c_str() + at + key.size());
}

struct StepResult {
  bool pass = false;
  std::int64_t sent = 0;
  std::int64_t missing = 0;  // frames some subscriber (or the server) had not got in time
  long udp_drops = 0;
  double achieved_fps = 0;  // the driver's sending rate
  double late_ms = 0;       // last frame in, after the last frame sent
  double cpu_pct = 0;       // the target's CPU over the sending time
  double cpu_s = 0;
  std::string why;  // of a failure
};

struct StepOptions {
  double seconds = 0.4;
  double drain_ms = 30;  // the backlog allowed at the end of a step (keeping up)
};

// One target with `subscribers` TCP subscribers, fed paced steps of marker frames over UDP,
// round-robin over `subjects` subjects with rising frame numbers.
class Session {
 public:
  Session(const Target& target, int subscribers, int subjects)
      : target_(target), subscriber_count_(subscribers) {
    subjects_ = static_cast<std::size_t>(std::max(1, subjects));
    next_frame_.assign(subjects_, kFirstFrame);
    lo_ = std::vector<std::atomic<std::int64_t>>(subjects_);
    hi_ = std::vector<std::atomic<std::int64_t>>(subjects_);
    for (std::size_t k = 0; k < subjects_; ++k) lo_[k] = hi_[k] = 0;
    make_templates();
    start();
  }
  ~Session() { stop(); }
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  const std::string& error() const { return error_; }
  pid_t pid() const { return child_ ? child_->pid() : -1; }

  StepResult step(double rate, const StepOptions& o) {
    StepResult r;
    if (!error_.empty()) {
      r.why = error_;
      return r;
    }
    const std::size_t s_count = subjects_;
    const auto n =
        std::max<std::int64_t>(static_cast<std::int64_t>(s_count), std::llround(rate * o.seconds));
    std::vector<std::int64_t> per(s_count, 0);
    for (std::int64_t i = 0; i < n; ++i) ++per[static_cast<std::size_t>(i) % s_count];
    for (std::size_t k = 0; k < s_count; ++k) {
      lo_[k].store(next_frame_[k], std::memory_order_relaxed);
      hi_[k].store(next_frame_[k] + per[k], std::memory_order_relaxed);
    }
    for (auto& c : counts_) c->store(0, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_seq_cst);
    const UdpState udp0 = udp_state(ports_.ingest_udp);
    const long out0 = subscriber_count_ == 0 && ports_.http ? server_frames_out(ports_.http) : 0;
    const double cpu0 = cpu_seconds_fine(child_->pid());
    // Frames go out in batches of `batch` (one sendmmsg) every batch periods, at least
    // 100 µs apart, so that the driver's system calls do not cap the rate it can offer.
    const double period = 1e9 / rate;
    const std::int64_t batch = std::clamp<std::int64_t>(std::llround(1e5 / period), 1, kMaxBatch);
    const std::int64_t start = now_ns() + 1'000'000;
    for (std::int64_t i = 0; i < n; i += batch) {
      const std::int64_t count = std::min(batch, n - i);
      for (std::int64_t j = 0; j < count; ++j) {
        const std::size_t k = static_cast<std::size_t>(i + j) % s_count;
        const Template& t = templates_[static_cast<std::size_t>(i + j) % templates_.size()];
        std::string& msg = out_[static_cast<std::size_t>(j)];
        msg.assign(t.text);
        patch_digits(msg, t.subject_at, kSubjectDigits, static_cast<std::int64_t>(k));
        patch_digits(msg, t.frame_at, kFrameDigits, next_frame_[k]++);
        iov_[static_cast<std::size_t>(j)] = {msg.data(), msg.size()};
        hdrs_[static_cast<std::size_t>(j)] = {};
        hdrs_[static_cast<std::size_t>(j)].msg_hdr.msg_iov = &iov_[static_cast<std::size_t>(j)];
        hdrs_[static_cast<std::size_t>(j)].msg_hdr.msg_iovlen = 1;
      }
      pace_until(start + static_cast<std::int64_t>(static_cast<double>(i + count - 1) * period));
      for (std::int64_t done = 0; done < count;) {
        const int w =
            sendmmsg(udp_, hdrs_.data() + done, static_cast<unsigned>(count - done), MSG_NOSIGNAL);
        if (w <= 0) break;
        done += w;
        r.sent += w;
      }
    }
    const std::int64_t sent_end = now_ns();
    const double cpu1 = cpu_seconds_fine(child_->pid());
    const double send_s = static_cast<double>(sent_end - start) / 1e9;
    r.achieved_fps = send_s > 0 ? static_cast<double>(n) / send_s : 0;
    r.cpu_s = cpu1 - cpu0;
    r.cpu_pct = send_s > 0 ? 100.0 * r.cpu_s / send_s : 0;
    // Complete: every subscriber has every frame of the step (without subscribers: the
    // server processed them all, the relay's socket is empty).
    const auto missing = [&]() -> std::int64_t {
      if (subscriber_count_ > 0) {
        std::int64_t m = 0;
        for (auto& c : counts_) m += std::max<std::int64_t>(0, n - c->load());
        return m;
      }
      if (ports_.http)
        return std::max<long>(0, out0 + static_cast<long>(n) - server_frames_out(ports_.http));
      return udp_state(ports_.ingest_udp).queued > 0 ? 1 : 0;
    };
    const std::int64_t give_up = sent_end + 1'000'000'000;
    std::int64_t done_at = 0;
    for (;;) {
      r.missing = missing();
      if (r.missing == 0) {
        done_at = now_ns();
        break;
      }
      if (now_ns() > give_up || (child_ && !child_->alive())) break;
      std::this_thread::sleep_for(std::chrono::microseconds(subscriber_count_ > 0 ? 200 : 2000));
    }
    r.udp_drops = udp_state(ports_.ingest_udp).drops - udp0.drops;
    r.late_ms = done_at ? static_cast<double>(done_at - sent_end) / 1e6 : 1000;
    const bool paced = r.achieved_fps >= 0.97 * rate && r.sent == n;
    r.pass = paced && r.missing == 0 && r.udp_drops == 0 && r.late_ms <= o.drain_ms;
    if (!paced) {
      r.why = "driver sent at " + std::to_string(static_cast<long>(r.achieved_fps)) + " fps";
    } else if (r.missing) {
      r.why = std::to_string(r.missing) + " frames missing after 1 s";
    } else if (r.udp_drops) {
      r.why = std::to_string(r.udp_drops) + " datagrams dropped by the socket";
    } else if (!r.pass) {
      char b[64];
      std::snprintf(b, sizeof b, "last frame %.1f ms after the last send", r.late_ms);
      r.why = b;
    }
    return r;
  }

  // The subject of index k is kSubjectPrefix + k in kSubjectDigits digits.
  static constexpr std::size_t kSubjectDigits = 4, kFrameDigits = 10;
  static constexpr std::int64_t kFirstFrame = 1'000'000'000;  // 10 digits for 9e9 frames
  static constexpr std::int64_t kMaxBatch = 64;

  // After a failed step: a fresh program (no backlog, no dropped subscriber carried over).
  void restart() {
    stop();
    error_.clear();
    start();
  }

 private:
  void start() {
    char tmpl[] = "/tmp/pigstream-capacity-XXXXXX";
    const char* d = mkdtemp(tmpl);
    if (!d) {
      error_ = "mkdtemp failed";
      return;
    }
    dir_ = d;
    const std::string ports_file = dir_ + "/ports.json";
    child_ = std::make_unique<Child>(target_, ports_file);
    const auto p = wait_for_ports(ports_file, *child_);
    std::remove(ports_file.c_str());
    if (!p) {
      error_ = target_.label + " did not start (no ports file)";
      return;
    }
    ports_ = *p;
    ep_ = epoll_create1(EPOLL_CLOEXEC);
    for (int i = 0; i < subscriber_count_; ++i) {
      const int fd = connect_loopback(SOCK_STREAM, ports_.subscribe_tcp);
      if (fd < 0) {
        error_ = "cannot connect subscriber " + std::to_string(i);
        return;
      }
      const int rcvbuf = 4 << 20;
      setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
      fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
      epoll_event ev{};
      ev.events = EPOLLIN;
      ev.data.u64 = static_cast<std::uint64_t>(i);
      epoll_ctl(ep_, EPOLL_CTL_ADD, fd, &ev);
      fds_.push_back(fd);
      counts_.push_back(std::make_unique<std::atomic<std::int64_t>>(0));
    }
    udp_ = connect_loopback(SOCK_DGRAM, ports_.ingest_udp);
    if (udp_ < 0) {
      error_ = "cannot connect the ingest socket";
      return;
    }
    stop_ = false;
    receiver_ = std::thread([this] { receive(); });
    // Let the target register the subscribers before the first frame.
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
  }

  void stop() {
    stop_ = true;
    if (receiver_.joinable()) receiver_.join();
    for (int fd : fds_) close(fd);
    fds_.clear();
    counts_.clear();
    if (udp_ >= 0) close(udp_);
    udp_ = -1;
    if (ep_ >= 0) close(ep_);
    ep_ = -1;
    child_.reset();
    if (!dir_.empty()) rmdir(dir_.c_str());
    dir_.clear();
  }

  // One marker datagram per pose, subject and frame number as fixed-width placeholders
  // patched per frame (no encoding while pacing).
  struct Template {
    std::string text;
    std::size_t subject_at = 0, frame_at = 0;
  };
  void make_templates() {
    const std::string subject = prefix() + std::string(kSubjectDigits, '0');
    for (const core::MarkerFrame& pose : poses()) {
      core::MarkerFrame f = pose;
      f.frame = kFirstFrame;
      f.time.reset();
      Template t;
      protocol::encode_markers(subject, f, t.text);
      t.subject_at = t.text.find(subject) + prefix().size();
      const std::string frame_key = "\"frame\":" + std::to_string(kFirstFrame);
      t.frame_at = t.text.find(frame_key) + frame_key.size() - kFrameDigits;
      templates_.push_back(std::move(t));
    }
    out_.resize(kMaxBatch);
    iov_.resize(kMaxBatch);
    hdrs_.resize(kMaxBatch);
  }
  static void patch_digits(std::string& s, std::size_t at, std::size_t width, std::int64_t v) {
    for (std::size_t i = width; i-- > 0; v /= 10) s[at + i] = static_cast<char>('0' + v % 10);
  }
  static std::string prefix() { return "cap" + std::to_string(getpid()) + "-"; }

  // Counts, per subscriber, the kinematics lines of the current step's frames.
  void receive() {
    std::vector<std::string> buffers(fds_.size());
    epoll_event events[64];
    std::vector<char> buf(1 << 18);
    const std::string subject_prefix = prefix();
    while (!stop_.load(std::memory_order_relaxed)) {
      const int k = epoll_wait(ep_, events, 64, 20);
      for (int e = 0; e < k; ++e) {
        const std::size_t i = events[e].data.u64;
        std::string& b = buffers[i];
        for (;;) {
          const ssize_t r = recv(fds_[i], buf.data(), buf.size(), 0);
          if (r <= 0) break;
          b.append(buf.data(), static_cast<std::size_t>(r));
        }
        std::size_t used = 0;
        std::int64_t got = 0;
        for (std::size_t nl; (nl = b.find('\n', used)) != std::string::npos; used = nl + 1) {
          const std::string_view m =
              std::string_view(b).substr(used, std::min<std::size_t>(nl - used, 200));
          if (string_field(m, "type") != "kinematics") continue;
          const std::string_view subject = string_field(m, "subject");
          if (subject.substr(0, subject_prefix.size()) != subject_prefix) continue;
          const std::string_view digits = subject.substr(subject_prefix.size());
          std::size_t s = 0;
          const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), s);
          const auto f = int_field(m, "frame");
          if (ec != std::errc() || !f || s >= lo_.size()) continue;
          if (*f >= lo_[s].load(std::memory_order_relaxed) &&
              *f < hi_[s].load(std::memory_order_relaxed))
            ++got;
        }
        b.erase(0, used);
        if (got) counts_[i]->fetch_add(got, std::memory_order_relaxed);
      }
    }
  }

  Target target_;
  int subscriber_count_;
  std::size_t subjects_ = 1;
  std::vector<std::int64_t> next_frame_;
  std::vector<std::atomic<std::int64_t>> lo_, hi_;  // the step's frames per subject
  std::unique_ptr<Child> child_;
  Ports ports_;
  std::string dir_, error_;
  int ep_ = -1, udp_ = -1;
  std::vector<int> fds_;
  std::vector<std::unique_ptr<std::atomic<std::int64_t>>> counts_;
  std::vector<Template> templates_;
  std::vector<std::string> out_;  // the batch being sent
  std::vector<iovec> iov_;
  std::vector<mmsghdr> hdrs_;
  std::atomic<bool> stop_{false};
  std::thread receiver_;
};

struct Knee {
  double max_fps = 0;     // highest rate passed (0: none)
  double failed_fps = 0;  // lowest rate failed above it (0: none, up to the cap)
  double cpu_pct_1000hz = -1;
  std::string error;
  std::vector<std::string> log;  // one line per step
};

struct SearchOptions {
  StepOptions step;
  double cap_fps = 256000;
  double precision = 1.1;  // stop bisecting when failed / passed is below this
  int retries = 1;         // a failed step is tried again this often on a fresh program
};

Knee search(const Target& target, int subscribers, int subjects, const SearchOptions& o) {
  Knee knee;
  Session s(target, subscribers, subjects);
  if (!s.error().empty()) {
    knee.error = s.error();
    return knee;
  }
  const auto run = [&](double rate, const StepOptions& step) {
    StepResult r;
    for (int attempt = 0; attempt <= o.retries; ++attempt) {
      r = s.step(rate, step);
      char line[240];
      std::snprintf(line, sizeof line, "%8.0f fps: %s (sent at %.0f fps, CPU %.1f%%) %s", rate,
                    r.pass ? "pass" : "FAIL", r.achieved_fps, r.cpu_pct, r.why.c_str());
      knee.log.push_back(line);
      if (r.pass) break;
      s.restart();
      if (!s.error().empty()) break;
    }
    return r;
  };
  // The CPU at 1000 Hz over a step of 1 s (the first step of the search, tried again like
  // the others when it fails).
  StepOptions one_second = o.step;
  one_second.seconds = 1.0;
  const StepResult at_1000 = run(1000, one_second);
  knee.cpu_pct_1000hz = at_1000.cpu_pct;
  double lo = 0, hi = 0;
  if (at_1000.pass) {
    lo = 1000;
  } else {
    hi = 1000;
  }
  while (hi == 0) {
    const double rate = std::min(lo * 2, o.cap_fps);
    if (rate <= lo) break;  // at the cap
    if (run(rate, o.step).pass) {
      lo = rate;
    } else {
      hi = rate;
    }
  }
  while (hi > 0 && (lo == 0 ? hi > 100 : hi / lo > o.precision)) {
    const double rate = lo == 0 ? hi / 2 : std::round(std::sqrt(lo * hi) / 10) * 10;
    if (run(rate, o.step).pass) {
      lo = rate;
    } else {
      hi = rate;
    }
  }
  knee.max_fps = lo;
  knee.failed_fps = hi;
  return knee;
}

std::string server_path(const std::string& self_path, const std::string& server) {
  return server.empty() ? default_server(self_path) : server;
}

Target capacity_server(const std::string& self_path, const std::string& server) {
  return server_target(server_path(self_path, server), {"--max-subjects", "1000"});
}

// ------------------------------------------------------------------ offline

// Runs `argv` (stdout and stderr to /dev/null); wall seconds, CPU seconds and peak RSS
// (KiB) of the child, or a negative time when it failed. The peak is the program's own
// VmHWM, read every 2 ms while it runs: wait4's ru_maxrss would also count this process's
// memory, which a forked child inherits until its exec.
struct ChildRun {
  double seconds = -1;
  double cpu_s = 0;
  long peak_rss_kib = 0;
};
ChildRun run_child(const std::vector<std::string>& argv) {
  ChildRun out;
  const std::int64_t t0 = now_ns();
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> a;
    for (const auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
    a.push_back(nullptr);
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    execv(a[0], a.data());
    std::_Exit(127);
  }
  if (pid < 0) return out;
  int status = 0;
  rusage ru{};
  for (;;) {
    const pid_t w = wait4(pid, &status, WNOHANG, &ru);
    if (w == pid) break;
    if (w < 0) return out;
    out.peak_rss_kib = std::max(out.peak_rss_kib, peak_rss_kib(pid));
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0)
    out.seconds = static_cast<double>(now_ns() - t0) / 1e9;
  out.cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
              static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e6;
  return out;
}

std::string beside(const std::string& self_path, const std::string& program) {
  const auto slash = self_path.rfind('/');
  return (slash == std::string::npos ? std::string(".") : self_path.substr(0, slash)) + "/" +
         program;
}

std::filesystem::path refdata_dir() {
  const char* env = std::getenv("PIGSTREAM_REFDATA");
  return (env && *env) ? std::filesystem::path(env)
                       : std::filesystem::path(PIGSTREAM_REFDATA_DEFAULT);
}

const std::vector<int>& cost_subscribers() {
  static const std::vector<int> v{1, 4, 16, 64, 256};
  return v;
}
const std::vector<int>& cost_subjects() {
  static const std::vector<int> v{1, 8, 64};
  return v;
}

struct Cost {
  double rate_hz = 0;
  double cpu_us_per_frame = 0;
  long rss_kib = 0;
  std::string error;
};

// One subject (or `subjects`, round-robin) at `rate` total for 1.5 s after a warm-up of
// 0.3 s (subjects created, subscribers' first lines); 256 subscribers at 1000 Hz are more
// than the driver reads on this machine, so a rate a subscriber cannot keep is halved.
Cost measure_cost(const Target& target, int subscribers, int subjects, double rate) {
  Cost c;
  for (; rate >= 100; rate /= 2) {
    Session s(target, subscribers, subjects);
    if (!s.error().empty()) {
      c.error = s.error();
      return c;
    }
    StepOptions warm{0.3, 1000};
    s.step(rate, warm);
    StepOptions measured{1.5, 1000};
    const StepResult r = s.step(rate, measured);
    c.rate_hz = rate;
    c.cpu_us_per_frame = r.sent > 0 ? r.cpu_s * 1e6 / static_cast<double>(r.sent) : 0;
    c.rss_kib = rss_kib(s.pid());
    if (r.missing == 0) return c;
  }
  c.error = "no rate >= 100 Hz kept by every subscriber";
  return c;
}

std::string knee_key(int subjects, int subscribers) {
  return std::to_string(subjects) + "subj_" + std::to_string(subscribers) + "subs";
}

constexpr const char* kCapacityUsage =
    "Usage: pigstream-bench capacity [options]\n"
    "The highest sustained UDP ingest (frames/s) with no loss, for pigstream-server and the\n"
    "do-nothing relay: doubling from 1000 then bisection, each step a short paced run that\n"
    "passes when every subscriber got every frame (without subscribers: the server counted\n"
    "them all out, the relay's socket is empty), no datagram was dropped, the driver kept\n"
    "its pace and the last frame arrived within --drain-ms of the last send.\n\n"
    "Options:\n"
    "  --server PATH   pigstream-server (default: beside pigstream-bench)\n"
    "  --subjects LIST subjects (round-robin at the total rate), default 1,8\n"
    "  --subs LIST     TCP subscribers, default 0,16\n"
    "  --seconds S     per step (default 0.4)\n"
    "  --drain-ms MS   backlog allowed at the end of a step (default 30)\n"
    "  --cap FPS       highest rate tried (default 256000)\n"
    "  --cost          also print the cost table (CPU per frame, RSS)\n"
    "  --offline       also print pigstream-process's offline figures\n";

}  // namespace

std::vector<Figure> capacity_figures(const std::string& self_path, const std::string& server,
                                     std::vector<std::string>& errors) {
  std::vector<Figure> figs;
  const SearchOptions o;
  const Target srv = capacity_server(self_path, server), relay = relay_target(self_path);
  for (int subjects : {1, 8}) {
    for (int subs : {0, 16}) {
      const std::string k = knee_key(subjects, subs);
      const Knee r = search(relay, subs, subjects, o);
      const Knee p = search(srv, subs, subjects, o);
      if (!r.error.empty()) errors.push_back("capacity relay " + k + ": " + r.error);
      if (!p.error.empty()) errors.push_back("capacity server " + k + ": " + p.error);
      if (!r.error.empty() || !p.error.empty()) continue;
      figs.push_back({"max_ingest_fps_" + k, p.max_fps});
      figs.push_back({"relay_max_ingest_fps_" + k, r.max_fps});
      figs.push_back({"max_ingest_ratio_" + k, r.max_fps > 0 ? p.max_fps / r.max_fps : 0});
      figs.push_back({"cpu_pct_1000hz_" + k, p.cpu_pct_1000hz});
      figs.push_back({"relay_cpu_pct_1000hz_" + k, r.cpu_pct_1000hz});
    }
  }
  figs.push_back({"max_ingest_cap_fps", o.cap_fps});
  return figs;
}

std::vector<Figure> cost_figures(const std::string& self_path, const std::string& server,
                                 std::vector<std::string>& errors) {
  std::vector<Figure> figs;
  const Target srv = capacity_server(self_path, server);
  for (int n : cost_subscribers()) {
    const Cost c = measure_cost(srv, n, 1, 1000);
    if (!c.error.empty()) {
      errors.push_back("cost " + std::to_string(n) + " subscribers: " + c.error);
      continue;
    }
    const std::string k = std::to_string(n) + "subs";
    figs.push_back({"cost_cpu_us_per_frame_" + k, c.cpu_us_per_frame});
    figs.push_back({"cost_rss_kib_" + k, static_cast<double>(c.rss_kib)});
    figs.push_back({"cost_rate_hz_" + k, c.rate_hz});
  }
  for (int n : cost_subjects()) {
    const Cost c = measure_cost(srv, 1, n, 1000);
    if (!c.error.empty()) {
      errors.push_back("cost " + std::to_string(n) + " subjects: " + c.error);
      continue;
    }
    const std::string k = std::to_string(n) + "subjects";
    figs.push_back({"cost_cpu_us_per_frame_" + k, c.cpu_us_per_frame});
    figs.push_back({"cost_rss_kib_" + k, static_cast<double>(c.rss_kib)});
    figs.push_back({"cost_rate_hz_" + k, c.rate_hz});
  }
  return figs;
}

std::vector<Figure> offline_figures(const std::string& self_path,
                                    std::vector<std::string>& errors) {
  std::vector<Figure> figs;
  const std::string process = beside(self_path, "pigstream-process");
  namespace fs = std::filesystem;
  // The walking reference trial (best of 5 runs, start-up included).
  const fs::path ref = refdata_dir() / "cadop-pyCGM/Test_Files";
  const auto walking = clients::C3dFrameReader::open(ref / "Movement_trial.c3d");
  if (walking.ok() && fs::exists(ref / "Static_trial.c3d")) {
    const auto frames = static_cast<double>((*walking)->head().frame_count);
    ChildRun best;
    for (int i = 0; i < 5; ++i) {
      const ChildRun r =
          run_child({process, "--static", (ref / "Static_trial.c3d").string(), "--trial",
                     (ref / "Movement_trial.c3d").string(), "--out", "/dev/null"});
      if (r.seconds < 0) {
        best = r;
        break;
      }
      if (best.seconds < 0 || r.seconds < best.seconds) best = r;
    }
    if (best.seconds > 0) {
      figs.push_back({"process_walking_fps", frames / best.seconds});
      figs.push_back({"process_walking_cpu_us_per_frame", best.cpu_s * 1e6 / frames});
      figs.push_back({"process_walking_peak_rss_kib", static_cast<double>(best.peak_rss_kib)});
    } else {
      errors.push_back("offline: pigstream-process failed on the walking trial");
    }
  } else {
    std::fprintf(stderr,
                 "pigstream-bench: %s not found (set PIGSTREAM_REFDATA): no walking-trial "
                 "offline figures\n",
                 ref.string().c_str());
  }
  // Synthetic trials written (streamed) to a temporary folder, then processed.
  char tmpl[] = "/tmp/pigstream-offline-XXXXXX";
  const char* d = mkdtemp(tmpl);
  if (!d) {
    errors.push_back("offline: mkdtemp failed");
    return figs;
  }
  const fs::path dir = d;
  const clients::SyntheticSubject subject;
  const fs::path stat = dir / "static.c3d";
  core::Status st = clients::write_synthetic_c3d(
      stat.string(), subject, clients::SyntheticTake::Static, subject.static_frame_count());
  for (std::size_t frames : {std::size_t{10000}, std::size_t{100000}}) {
    const fs::path trial = dir / ("trial" + std::to_string(frames) + ".c3d");
    if (st.ok())
      st = clients::write_synthetic_c3d(trial.string(), subject, clients::SyntheticTake::Trial,
                                        frames);
    if (!st.ok()) {
      errors.push_back("offline: writing the synthetic trial: " + st.message());
      break;
    }
    const ChildRun r = run_child(
        {process, "--static", stat.string(), "--trial", trial.string(), "--out", "/dev/null"});
    fs::remove(trial);
    if (r.seconds < 0) {
      errors.push_back("offline: pigstream-process failed on the synthetic trial");
      continue;
    }
    const std::string k = frames == 10000 ? "10k" : "100k";
    figs.push_back({"process_synthetic_" + k + "_fps", static_cast<double>(frames) / r.seconds});
    figs.push_back({"process_synthetic_" + k + "_cpu_us_per_frame",
                    r.cpu_s * 1e6 / static_cast<double>(frames)});
    figs.push_back(
        {"process_synthetic_" + k + "_peak_rss_kib", static_cast<double>(r.peak_rss_kib)});
  }
  fs::remove_all(dir);
  return figs;
}

int capacity_main(int argc, char** argv, const std::string& self_path) {
  std::string server;
  std::vector<int> subjects{1, 8}, subs{0, 16};
  SearchOptions o;
  bool cost = false, offline = false, help = false;
  const std::map<std::string, bool*> flags{
      {"--cost", &cost}, {"--offline", &offline}, {"--help", &help}, {"-h", &help}};
  const std::map<std::string, std::function<void(const char*)>> values{
      {"--server", [&](const char* v) { server = v; }},
      {"--subjects", [&](const char* v) { subjects = int_list(v); }},
      {"--subs", [&](const char* v) { subs = int_list(v); }},
      {"--seconds", [&](const char* v) { o.step.seconds = std::atof(v); }},
      {"--drain-ms", [&](const char* v) { o.step.drain_ms = std::atof(v); }},
      {"--cap", [&](const char* v) { o.cap_fps = std::atof(v); }}};
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (auto f = flags.find(a); f != flags.end()) {
      *f->second = true;
    } else if (auto h = values.find(a); h != values.end() && i + 1 < argc) {
      h->second(argv[++i]);
    } else {
      std::fprintf(stderr, "pigstream-bench capacity: error: %s is unknown or needs a value\n",
                   a.c_str());
      return 2;
    }
  }
  if (help) {
    std::fputs(kCapacityUsage, stdout);
    return 0;
  }
  if (o.step.seconds <= 0 || o.step.seconds > 60 || o.cap_fps < 1000 || o.cap_fps > 1e6) {
    std::fprintf(stderr, "pigstream-bench capacity: error: --seconds or --cap out of range\n");
    return 2;
  }
  for (int n : subjects)
    if (n < 1 || n > 1000) return std::fprintf(stderr, "bad --subjects\n"), 2;
  for (int n : subs)
    if (n < 0 || n > 1000) return std::fprintf(stderr, "bad --subs\n"), 2;
  const Target srv = capacity_server(self_path, server), relay = relay_target(self_path);
  bool ok = true;
  for (int sj : subjects) {
    for (int sb : subs) {
      const std::string k = knee_key(sj, sb);
      Knee r = search(relay, sb, sj, o), p = search(srv, sb, sj, o);
      for (const auto* knee : {&r, &p}) {
        const char* label = knee == &r ? "relay" : "server";
        for (const auto& l : knee->log) std::printf("%-16s %-6s %s\n", k.c_str(), label, l.c_str());
        if (!knee->error.empty()) {
          std::printf("%-16s %-6s error: %s\n", k.c_str(), label, knee->error.c_str());
          ok = false;
          continue;
        }
        std::printf("%-16s %-6s max %.0f fps (failed at %.0f), CPU at 1000 Hz %.1f%%\n", k.c_str(),
                    label, knee->max_fps, knee->failed_fps, knee->cpu_pct_1000hz);
      }
      if (r.max_fps > 0) std::printf("%-16s ratio  %.2f\n", k.c_str(), p.max_fps / r.max_fps);
      std::fflush(stdout);
    }
  }
  std::vector<std::string> errors;
  std::vector<Figure> more;
  if (cost) {
    for (auto& f : cost_figures(self_path, server, errors)) more.push_back(f);
  }
  if (offline) {
    for (auto& f : offline_figures(self_path, errors)) more.push_back(f);
  }
  for (const auto& f : more) std::printf("%-40s %.6g\n", f.key.c_str(), f.value);
  for (const auto& e : errors) std::printf("error: %s\n", e.c_str());
  return ok && errors.empty() ? 0 : 1;
}

}  // namespace pigstream::bench
