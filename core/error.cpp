#include "core/error.h"

namespace drapelab::internal {

void ThrowCheckFailure(const char* file, int line, const char* condition,
                       const std::string& message) {
  std::ostringstream out;
  out << "internal check failed at " << file << ":" << line << ": (" << condition << ") "
      << message;
  throw std::logic_error(out.str());
}

}  // namespace drapelab::internal
