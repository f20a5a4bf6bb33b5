#pragma once
// Helpers for tests that run the built `engarde` binary: where it is (beside the test binary,
// both in the build folder's top level), running it with its output captured, and a scratch
// folder that removes itself.
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace engarde::test {

namespace fs = std::filesystem;

/// The `engarde` binary: CMake puts every test and the CLI in the build folder's top level, so
/// it sits beside this test's own executable.
inline std::string engarde_binary() {
  return (fs::read_symlink("/proc/self/exe").parent_path() / "engarde").string();
}

inline std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + p.string());
}

/// A fresh folder under /tmp, removed with everything in it when the object goes.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& tag) {
    std::string tmpl = (fs::temp_directory_path() / ("engarde_" + tag + "_XXXXXX")).string();
    if (!::mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

struct CliResult {
  int exit_code = -1;  ///< the exit status, or 128 + signal when it was killed
  std::string out, err;
};

/// Start `engarde args...` with stdout and stderr going to files in `io_dir`; returns its pid.
inline pid_t spawn_cli(const std::vector<std::string>& args, const fs::path& io_dir,
                       const std::string& tag = "cli") {
  const std::string out = (io_dir / (tag + ".stdout")).string();
  const std::string err = (io_dir / (tag + ".stderr")).string();
  const std::string bin = engarde_binary();
  std::vector<std::string> argv_s{bin};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    const int fo = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fe = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fo < 0 || fe < 0) ::_exit(126);
    ::dup2(fo, 1);
    ::dup2(fe, 2);
    ::execv(bin.c_str(), argv.data());
    ::_exit(127);
  }
  return pid;
}

inline CliResult wait_cli(pid_t pid, const fs::path& io_dir, const std::string& tag = "cli") {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  CliResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = read_text(io_dir / (tag + ".stdout"));
  r.err = read_text(io_dir / (tag + ".stderr"));
  return r;
}

/// Run `engarde args...` to its end.
inline CliResult run_cli(const std::vector<std::string>& args, const fs::path& io_dir) {
  return wait_cli(spawn_cli(args, io_dir), io_dir);
}

}  // namespace engarde::test
