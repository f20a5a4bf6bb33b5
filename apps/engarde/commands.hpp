#pragma once
// The subcommands of the engarde tool, one function each (apps/engarde/*_command.cpp).
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"

namespace engarde::cli {

int study_command(const std::string& path, const std::vector<Override>& sets, const std::string& out_dir,
                  int jobs, bool resume);

}  // namespace engarde::cli
