#include "engarde/simulation/study.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstring>

#include "engarde/simulation/run_record.hpp"

namespace engarde {
namespace {

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_signal(int) { g_stop = 1; }

// Installs the stop handlers for the duration of a study and restores the old ones after.
struct SignalScope {
  struct sigaction old_int {}, old_term {};
  SignalScope() {
    g_stop = 0;
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int);
    sigaction(SIGTERM, &sa, &old_term);
  }
  ~SignalScope() {
    sigaction(SIGINT, &old_int, nullptr);
    sigaction(SIGTERM, &old_term, nullptr);
  }
};

bool write_all(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::write(fd, s.data() + off, s.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

}  // namespace

RunRecord run_one(const StudyRun& run, int index) {
  RunRecord r;
  r.index = index;
  r.attack = run.attack;
  r.variant = run.variant;
  r.attack_kind = run.attack_kind;
  try {
    SimOptions o;
    o.record_trajectory = false;
    r.metrics = compute_metrics(simulate(run.scenario, o));
  } catch (const std::exception& e) {
    r.error = e.what();
  }
  return r;
}

StudyOutcome run_study(const std::vector<StudyRun>& runs, const StudyOptions& opt) {
  SignalScope signals;
  StudyOutcome out;
  std::vector<int> todo;
  for (int i = 0; i < static_cast<int>(runs.size()); ++i)
    if (!opt.skip.count(i)) todo.push_back(i);
  auto deliver = [&](RunRecord r) {
    if (opt.on_record) opt.on_record(r);
    out.records.push_back(std::move(r));
  };

  const int jobs = std::max(1, std::min<int>(opt.jobs, static_cast<int>(todo.size())));
  // Which worker runs which run: the variants of one attack go to the same worker in turn, so
  // it computes the attack's undefended hit and physical limit once (SimOptions::
  // reuse_attack_facts); the attacks are dealt out in turn. With fewer attacks than workers,
  // the runs are dealt out one by one.
  std::vector<int> worker_of(runs.size(), 0);
  {
    std::set<int> attacks;
    for (int i : todo) attacks.insert(runs[i].attack);
    int group = -1, last_attack = -1, k = 0;
    for (int i : todo) {
      if (runs[i].attack != last_attack) ++group, last_attack = runs[i].attack;
      worker_of[i] = (static_cast<int>(attacks.size()) >= jobs ? group : k) % jobs;
      ++k;
    }
  }
  if (jobs == 1) {
    for (int i : todo) {
      if (g_stop) break;
      deliver(run_one(runs[i], i));
    }
  } else {
    struct Worker {
      pid_t pid = -1;
      int fd = -1;
      std::string buffer;
    };
    std::vector<Worker> workers(jobs);
    for (int w = 0; w < jobs; ++w) {
      int p[2];
      if (pipe(p) != 0) throw std::runtime_error(std::string("pipe: ") + std::strerror(errno));
      const pid_t pid = fork();
      if (pid < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
      if (pid == 0) {
        // Worker: its runs of the to-do list (worker_of); one JSON line each. The parent
        // decides when to stop: a worker just ends on SIGTERM (default action).
        signal(SIGTERM, SIG_DFL);
        signal(SIGINT, SIG_IGN);
        ::close(p[0]);
        for (int i : todo)
          if (worker_of[i] == w && !write_all(p[1], record_to_json_line(run_one(runs[i], i)))) break;
        ::close(p[1]);
        _exit(0);
      }
      ::close(p[1]);
      workers[w].pid = pid;
      workers[w].fd = p[0];
    }
    int open = jobs;
    while (open > 0 && !g_stop) {
      std::vector<pollfd> fds;
      std::vector<int> who;
      for (int w = 0; w < jobs; ++w)
        if (workers[w].fd >= 0) fds.push_back({workers[w].fd, POLLIN, 0}), who.push_back(w);
      if (poll(fds.data(), fds.size(), 200) < 0 && errno != EINTR) break;
      for (size_t k = 0; k < fds.size(); ++k) {
        if (!(fds[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
        Worker& wk = workers[who[k]];
        char buf[65536];
        const ssize_t n = ::read(wk.fd, buf, sizeof buf);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
          ::close(wk.fd);
          wk.fd = -1;
          --open;
          continue;
        }
        wk.buffer.append(buf, static_cast<size_t>(n));
        for (size_t nl; (nl = wk.buffer.find('\n')) != std::string::npos;) {
          RunRecord r;
          std::string err;
          if (record_from_json_line(wk.buffer.substr(0, nl), &r, &err)) deliver(std::move(r));
          wk.buffer.erase(0, nl + 1);
        }
      }
    }
    for (Worker& wk : workers) {
      if (g_stop && wk.pid > 0) kill(wk.pid, SIGTERM);
      if (wk.fd >= 0) ::close(wk.fd);
      int status = 0;
      if (wk.pid > 0) waitpid(wk.pid, &status, 0);
    }
  }
  out.interrupted = g_stop != 0;
  std::sort(out.records.begin(), out.records.end(),
            [](const RunRecord& a, const RunRecord& b) { return a.index < b.index; });
  return out;
}

}  // namespace engarde
