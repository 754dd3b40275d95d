// Error types shared by every module.
//
// InputError is the one error a user can fix: a bad file, a bad value, a bad option. Its
// message names the file (or option), the field and the fix. The command line maps it to
// exit code 2. Anything else escaping to main is a bug and maps to exit code 1.
#pragma once

#include <stdexcept>
#include <string>

namespace incise {

/// A problem with what the user gave us (file, value, option). Exit code 2.
class InputError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

/// A simulation that cannot continue stably (the report says why). Exit code 3.
class UnstableError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

} // namespace incise
