// Files for a broker with TLS and a password: made fresh by each test that
// needs them, with openssl and mosquitto_passwd.
#pragma once

#include <fmt/format.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace mimu::test {

// A certificate authority, a broker certificate for 127.0.0.1, a client
// certificate and a mosquitto password file, made with openssl and
// mosquitto_passwd in a fresh folder.
struct SecureFiles {
  std::filesystem::path dir;
  std::string ca, server_cert, server_key, client_cert, client_key, passwd, password_file;
};

inline SecureFiles make_secure_files() {
  SecureFiles f;
  f.dir = std::filesystem::temp_directory_path() / fmt::format("mimu_mqtt_tls_{}", ::getpid());
  std::filesystem::remove_all(f.dir);
  std::filesystem::create_directories(f.dir);
  const auto p = [&](const char* n) { return (f.dir / n).string(); };
  f.ca = p("ca.crt");
  f.server_cert = p("server.crt");
  f.server_key = p("server.key");
  f.client_cert = p("client.crt");
  f.client_key = p("client.key");
  f.passwd = p("passwd");
  f.password_file = p("password.txt");
  const std::string ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
  const std::string cmd = fmt::format(
      "cd '{0}' && openssl req -x509 {1} -keyout ca.key -out ca.crt -days 2 -subj /CN=mimu-test-ca"
      " && openssl req {1} -keyout server.key -out server.csr -subj /CN=127.0.0.1"
      " && printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext"
      " && openssl x509 -req -in server.csr -CA ca.crt -CAkey ca.key -CAcreateserial"
      " -out server.crt -days 2 -extfile san.ext"
      " && openssl req {1} -keyout client.key -out client.csr -subj /CN=mimu-client"
      " && openssl x509 -req -in client.csr -CA ca.crt -CAkey ca.key -CAcreateserial"
      " -out client.crt -days 2"
      " && mosquitto_passwd -b -c passwd mimu 'c0rrect horse'"
      // The broker drops root for its own user, which must read these.
      " && chmod 644 ca.crt server.crt server.key passwd > /dev/null 2>&1",
      f.dir.string(), ec);
  if (std::system((cmd + " > /dev/null 2>&1").c_str()) != 0) f.dir.clear();
  { std::ofstream(f.password_file) << "c0rrect horse\n"; }
  return f;
}

}  // namespace mimu::test
