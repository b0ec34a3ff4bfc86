// Setup-time errors: bad config files and bad parameters, with the file, line and key they concern.
#pragma once

#include <stdexcept>
#include <string>

namespace metabench::config {

// Thrown while loading or validating configuration. The daemon refuses to start on it.
class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string file, int line, std::string key, std::string message);

  const std::string& file() const { return file_; }
  int line() const { return line_; }  // 0 when unknown
  const std::string& key() const { return key_; }
  const std::string& message() const { return message_; }

 private:
  std::string file_;
  int line_;
  std::string key_;
  std::string message_;
};

}  // namespace metabench::config
