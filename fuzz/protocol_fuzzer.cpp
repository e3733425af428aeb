// libFuzzer target for the hub protocol's decoders: the input is a
// byte stream from a client; every message in it goes through the decoder
// the server runs, and through the JSON and binary parsers behind it. The
// decoders must never crash, hang or read out of bounds, whatever the bytes.
// Built with clang++-14 -fsanitize=fuzzer,address,undefined (fuzz/CMakeLists.txt).
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include "mimu/hub/server/protocol.hpp"

using namespace mimu::hub::proto;

namespace {

void parse_payload(MsgType type, std::string_view payload) {
  try {
    switch (type) {
      case MsgType::kHello:
        (void)parse_hello(payload);
        break;
      case MsgType::kRequest:
        (void)parse_request(payload);
        break;
      case MsgType::kData:
        (void)decode_data(payload);
        break;
      default:
        break;
    }
  } catch (const std::invalid_argument&) {
    // the answer to malformed input: an error, never a crash
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string_view in(reinterpret_cast<const char*>(data), size);
  // The server's view: a stream of messages, until more bytes are needed or it is malformed.
  std::string_view rest = in;
  for (int n = 0; n < 1000; ++n) {
    const DecodeResult r = decode_message(rest, kMaxClientMessage);
    if (r.status != DecodeResult::Status::kMessage) break;
    if (r.consumed == 0 || r.consumed > rest.size()) __builtin_trap();  // would loop or overrun
    parse_payload(r.message.type, r.message.payload);
    rest.remove_prefix(r.consumed);
  }
  // The client's view of a hub message, and the raw payload parsers directly.
  (void)decode_message(in, kMaxHubMessage);
  parse_payload(MsgType::kData, in);
  parse_payload(MsgType::kRequest, in);
  parse_payload(MsgType::kHello, in);
  return 0;
}
