// Reference lockstep SUT client in C++17: the testbed's built-in `direct` SUT, written from
// bridge/README.md alone (ZeroMQ DEALER + JSON frames). Episodes it drives give the same
// summaries as `--sut direct`, byte for byte.
//
//   sut_client tcp://127.0.0.1:5600
//   sut_client --fleet tcp://127.0.0.1:5600   # protocol 2: every unit it is given, as `direct`
//   sut_client --logistics tcp://127.0.0.1:5600  # protocol 2, and the logistics planner
//                                                # (resupply.planner = "external") as `nearest`
#include <zmq.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

using nlohmann::json;

namespace {

constexpr const char* kProtocol = "mjtestbed-lockstep/1";
constexpr const char* kProtocolFleet = "mjtestbed-lockstep/2";
constexpr double kPi = 3.141592653589793;
constexpr double kLookaheadM = 4.0;
constexpr double kYawGain = 2.0;
const double kTurnInPlaceRad = 35.0 * (kPi / 180.0);  // as Python's math.radians(35)
// Python's `c ** 2` is the C library's pow(c, 2.0), which is not c * c in about one value in a
// thousand; a compiler folds pow(c, 2.0) with a constant 2 into c * c, so the 2 is read at run
// time.
volatile double kTwo = 2.0;

// Python's float modulo: the result takes the divisor's sign (std::fmod keeps the dividend's).
double py_mod(double a, double b) {
  double m = std::fmod(a, b);
  if (m != 0.0 && ((b < 0.0) != (m < 0.0))) m += b;
  return m;
}

double wrap(double a) { return py_mod(a + kPi, 2.0 * kPi) - kPi; }

// Python's max(a, b) / min(a, b): the first argument unless the second is strictly beyond it.
double py_max(double a, double b) { return b > a ? b : a; }
double py_min(double a, double b) { return b < a ? b : a; }

// A double as JSON that reads back to the same bits (always with a '.' or an exponent).
std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  std::string s(buf);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

// What the follower reads of one tick: the observation's head, the unit's manifest entity and
// its telemetry.
struct Reading {
  std::string schema_version;
  long long episode = 0, tick = 0;
  double sim_time_s = 0.0;
  double fuel = 100.0;
  std::string status = "NOMINAL";
  double x = 0.0, y = 0.0;
  double quat[4] = {1.0, 0.0, 0.0, 0.0};
};

struct Direct {
  json start;
  double route[2][2];
  double s[2];
  size_t idx = 0;

  explicit Direct(const json& st) : start(st) {
    route[0][0] = st["start_xy"][0];
    route[0][1] = st["start_xy"][1];
    route[1][0] = st["goal_xy"][0];
    route[1][1] = st["goal_xy"][1];
    s[0] = 0.0;
    s[1] = std::hypot(route[1][0] - route[0][0], route[1][1] - route[0][1]);
  }

  void steer(double x, double y, double yaw, double* speed, double* yaw_rate) {
    // The closest route point from the last one on (numpy's argmin: the first minimum).
    size_t best = idx;
    double best_d2 = 0.0;
    for (size_t i = idx; i < 2; ++i) {
      double dx = route[i][0] - x, dy = route[i][1] - y;
      double d2 = dx * dx + dy * dy;
      if (i == idx || d2 < best_d2) {
        best = i;
        best_d2 = d2;
      }
    }
    idx = best;
    double target = s[idx] + kLookaheadM;
    size_t j = 0;
    while (j < 2 && s[j] < target) ++j;  // numpy searchsorted, side='left'
    if (j > 1) j = 1;
    double tx = route[j][0], ty = route[j][1];
    double gx = route[1][0], gy = route[1][1];
    double err = wrap(std::atan2(ty - y, tx - x) - yaw);
    double max_yaw = start["max_yaw_rate_rps"];
    double max_speed = start["max_speed_mps"];
    double goal_radius = start["goal_radius_m"];
    *yaw_rate = py_max(-max_yaw, py_min(max_yaw, kYawGain * err));
    double dist_goal = std::sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y));
    double c = py_max(0.0, std::cos(err));
    double v = max_speed * std::pow(c, kTwo);  // Python's c ** 2: the C library's pow
    if (std::fabs(err) > kTurnInPlaceRad) v = 0.0;  // turn on the spot rather than drive wide
    *speed = py_min(v, max_speed * py_max(0.25, dist_goal / (3.0 * goal_radius)));
  }

  // The SutCommand object of one tick (the telemetry is the observation's or a fleet unit's).
  std::string sut_command(const Reading& r) {
    double speed = 0.0, yaw_rate = 0.0;
    bool request = false;
    if (r.status != "DISABLED") {
      const double w = r.quat[0], qx = r.quat[1], qy = r.quat[2], qz = r.quat[3];
      double yaw = std::atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));
      steer(r.x, r.y, yaw, &speed, &yaw_rate);
      request = r.fuel < start["request_pct"].get<double>() && r.status != "RESUPPLYING";
    }
    return std::string("{\"schema_version\":") + json(r.schema_version).dump() +
           ",\"scenario_id\":" + start["scenario_id"].dump() +
           ",\"tick\":" + std::to_string(r.tick) + ",\"sim_time_s\":" + num(r.sim_time_s) +
           ",\"entity_id\":" + start["entity_id"].dump() + ",\"speed_mps\":" + num(speed) +
           ",\"yaw_rate_rps\":" + num(yaw_rate) +
           ",\"request_resupply\":" + (request ? "true" : "false") + "}";
  }

  std::string command(const Reading& r) {
    return std::string("{\"type\":\"command\",\"episode\":") + std::to_string(r.episode) +
           ",\"command\":" + sut_command(r) + "}";
  }
};

// One unit's Reading from a parsed fleet_observation (its manifest entity and telemetry).
Reading reading_of(const json& obs, const json& tel, const json& own_id) {
  Reading r;
  r.schema_version = obs["manifest"]["schema_version"].get<std::string>();
  r.episode = obs["episode"].get<long long>();
  r.tick = obs["tick"].get<long long>();
  r.sim_time_s = obs["sim_time_s"].get<double>();
  for (const auto& ent : obs["manifest"]["entities"]) {
    if (ent["id"] == own_id) {
      r.fuel = ent.value("fuel_pct", 100.0);
      r.status = ent.value("status", std::string("NOMINAL"));
    }
  }
  r.x = tel["position_m"][0];
  r.y = tel["position_m"][1];
  for (int i = 0; i < 4; ++i) r.quat[i] = tel["quat_wxyz"][i];
  return r;
}

// Reads an `observation` frame (protocol 1, every tick) as it is parsed, keeping only what the
// follower uses: no document is built, so a tick costs the parse alone (nlohmann's SAX
// interface). Other frames are parsed into a json document instead.
class ObservationReader : public nlohmann::json_sax<json> {
 public:
  explicit ObservationReader(std::string own_id) : own_id_(std::move(own_id)) {}
  std::string type;
  Reading reading;

  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t v) override { return number(double(v), v); }
  bool number_unsigned(number_unsigned_t v) override { return number(double(v), (long long)v); }
  bool number_float(number_float_t v, const string_t&) override { return number(v, 0); }
  bool binary(binary_t&) override { return value(); }
  bool string(string_t& v) override {
    const Role parent = where();
    if (parent == Role::kRoot && key_ == "type") type = v;
    if (parent == Role::kManifest && key_ == "schema_version") reading.schema_version = v;
    if (parent == Role::kEntity && key_ == "id") entity_id_ = v;
    if (parent == Role::kEntity && key_ == "status") entity_status_ = v;
    return value();
  }
  bool key(string_t& k) override {
    key_ = k;
    return true;
  }
  bool start_object(std::size_t) override { return open(false); }
  bool start_array(std::size_t) override { return open(true); }
  bool end_object() override {
    if (stack_.back().role == Role::kEntity && entity_id_ == own_id_) {
      reading.fuel = entity_fuel_;
      reading.status = entity_status_;
    }
    return close();
  }
  bool end_array() override { return close(); }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override {
    return false;
  }

 private:
  enum class Role { kNone, kRoot, kManifest, kEntities, kEntity, kTelemetry, kPosition, kQuat, kOther };
  struct Frame {
    Role role;
    bool array;
    int index;
  };
  std::vector<Frame> stack_;
  std::string own_id_, key_, entity_id_, entity_status_;
  double entity_fuel_ = 100.0;

  Role where() const { return stack_.empty() ? Role::kNone : stack_.back().role; }
  // The array index of the value being read (-1 in an object); advances the array's count.
  int next_index() {
    if (stack_.empty() || !stack_.back().array) return -1;
    return stack_.back().index++;
  }
  bool value() {
    next_index();
    return true;
  }
  bool number(double v, long long whole) {
    const Role parent = where();
    const int i = next_index();
    if (parent == Role::kRoot && key_ == "episode") reading.episode = whole;
    if (parent == Role::kRoot && key_ == "tick") reading.tick = whole;
    if (parent == Role::kRoot && key_ == "sim_time_s") reading.sim_time_s = v;
    if (parent == Role::kEntity && key_ == "fuel_pct") entity_fuel_ = v;
    if (parent == Role::kPosition && i == 0) reading.x = v;
    if (parent == Role::kPosition && i == 1) reading.y = v;
    if (parent == Role::kQuat && i >= 0 && i < 4) reading.quat[i] = v;
    return true;
  }
  bool open(bool array) {
    const Role parent = where();
    next_index();
    Role role = Role::kOther;
    if (parent == Role::kNone) role = Role::kRoot;
    if (parent == Role::kRoot && key_ == "manifest") role = Role::kManifest;
    if (parent == Role::kRoot && key_ == "telemetry") role = Role::kTelemetry;
    if (parent == Role::kManifest && key_ == "entities" && array) role = Role::kEntities;
    if (parent == Role::kEntities && !array) role = Role::kEntity;
    if (parent == Role::kTelemetry && key_ == "position_m" && array) role = Role::kPosition;
    if (parent == Role::kTelemetry && key_ == "quat_wxyz" && array) role = Role::kQuat;
    if (role == Role::kEntity) {
      entity_id_.clear();
      entity_status_ = "NOMINAL";
      entity_fuel_ = 100.0;
    }
    stack_.push_back({role, array, 0});
    return true;
  }
  bool close() {
    stack_.pop_back();
    return true;
  }
};

// Protocol 2: one Direct per unit of a fleet_episode_start, each from its own start to its goal.
std::vector<std::pair<std::string, Direct>> unit_drivers(const json& start) {
  std::vector<std::pair<std::string, Direct>> out;
  for (const auto& unit : start["units"]) {
    json own = start;
    own["entity_id"] = unit["entity_id"];
    own["start_xy"] = unit["start_xy"];
    own["goal_xy"] = unit["goal_xy"];
    own["request_pct"] = unit["request_pct"];
    out.emplace_back(unit["entity_id"].get<std::string>(), Direct(own));
  }
  return out;
}

// The built-in `nearest` logistics planner: each waiting request, oldest first, gets the free
// tanker with cargo nearest to the unit (squared distance, ties in fleet order), not one taken
// this tick or refused for it before; with none, a denial.
std::string nearest_orders(const json& view) {
  static const std::set<std::string> free_states = {"idle", "homebound", "moving", "held"};
  std::set<std::string> taken;
  std::string out;
  for (const auto& req : view["requests"]) {
    const double rx = req["position_xy"][0], ry = req["position_xy"][1];
    std::set<std::string> refused;
    for (const auto& r : req["refused_tankers"]) refused.insert(r.get<std::string>());
    std::vector<std::pair<double, std::string>> free;
    for (const auto& t : view["tankers"]) {
      const std::string id = t["id"];
      if (!free_states.count(t["state"].get<std::string>()) || t["lost"].get<bool>() ||
          t["disabled"].get<bool>() || !(t["cargo_pct"].get<double>() > 0.0) || taken.count(id) ||
          refused.count(id))
        continue;
      const double dx = t["position_xy"][0].get<double>() - rx;
      const double dy = t["position_xy"][1].get<double>() - ry;
      free.emplace_back(dx * dx + dy * dy, id);
    }
    std::stable_sort(free.begin(), free.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    if (!out.empty()) out += ",";
    const std::string customer = req["customer"].dump();
    if (!free.empty()) {
      taken.insert(free[0].second);
      out += "{\"op\":\"dispatch\",\"tanker\":" + json(free[0].second).dump() +
             ",\"customer\":" + customer + "}";
    } else {
      out += "{\"op\":\"deny\",\"customer\":" + customer +
             ",\"reason\":\"no tanker free with cargo and a route to it\"}";
    }
  }
  return out;
}

std::string fleet_command(std::vector<std::pair<std::string, Direct>>& drivers, const json& obs,
                          bool plans) {
  std::string cmds;
  for (const auto& unit : obs["units"]) {
    for (auto& [id, d] : drivers) {
      if (id == unit["entity_id"].get<std::string>()) {
        if (!cmds.empty()) cmds += ",";
        cmds += d.sut_command(reading_of(obs, unit["telemetry"], unit["entity_id"]));
      }
    }
  }
  std::string orders;
  if (plans && obs.contains("logistics") && obs["logistics"].is_object())
    orders = ",\"orders\":[" + nearest_orders(obs["logistics"]) + "]";
  return std::string("{\"type\":\"fleet_command\",\"episode\":") + obs["episode"].dump() +
         ",\"commands\":[" + cmds + "]" + orders + "}";
}

bool send(void* sock, const std::string& text) {
  return zmq_send(sock, text.data(), text.size(), 0) == static_cast<int>(text.size());
}

// The first frame of a message (terrain frames after an episode_start are read and skipped).
bool recv_head(void* sock, std::string* head) {
  zmq_msg_t part;
  bool first = true;
  int more = 1;
  while (more) {
    zmq_msg_init(&part);
    if (zmq_msg_recv(&part, sock, 0) < 0) {
      zmq_msg_close(&part);
      return false;
    }
    if (first) head->assign(static_cast<const char*>(zmq_msg_data(&part)), zmq_msg_size(&part));
    first = false;
    more = zmq_msg_more(&part);
    zmq_msg_close(&part);
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string flag = argc == 3 ? argv[1] : "";
  const bool fleet = flag == "--fleet" || flag == "--logistics";
  if (argc != 2 && !fleet) {
    std::cerr << "usage: sut_client [--fleet | --logistics] ENDPOINT\n";
    return 64;
  }
  const char* endpoint = argv[argc - 1];
  void* ctx = zmq_ctx_new();
  void* sock = zmq_socket(ctx, ZMQ_DEALER);
  int linger = 1000;
  zmq_setsockopt(sock, ZMQ_LINGER, &linger, sizeof linger);
  if (zmq_connect(sock, endpoint) != 0) {
    std::cerr << "cannot connect to " << endpoint << ": " << zmq_strerror(zmq_errno()) << "\n";
    return 1;
  }
  send(sock, std::string("{\"type\":\"hello\",\"protocol\":\"") +
                 (fleet ? kProtocolFleet : kProtocol) + "\",\"sut_name\":\"direct\"}");
  std::vector<Direct> driver;
  std::vector<std::pair<std::string, Direct>> drivers;
  int code = 1;
  std::string head;
  while (recv_head(sock, &head)) {
    if (!driver.empty()) {  // in an episode of protocol 1: read an observation as it parses
      ObservationReader obs(driver[0].start["entity_id"].get<std::string>());
      if (json::sax_parse(head, &obs) && obs.type == "observation") {
        send(sock, driver[0].command(obs.reading));
        continue;
      }
    }
    json msg = json::parse(head, nullptr, false);
    if (msg.is_discarded() || !msg.contains("type")) continue;
    const std::string kind = msg["type"];
    if (kind == "episode_start") {
      driver.assign(1, Direct(msg));
      send(sock, "{\"type\":\"ready\",\"episode\":" + msg["episode"].dump() + "}");
    } else if (kind == "fleet_episode_start") {
      drivers = unit_drivers(msg);
      send(sock, "{\"type\":\"ready\",\"episode\":" + msg["episode"].dump() + "}");
    } else if (kind == "fleet_observation") {
      send(sock, fleet_command(drivers, msg, flag == "--logistics"));
    } else if (kind == "shutdown") {
      code = 0;
      break;
    } else if (kind == "reject") {
      std::cerr << "rejected: " << msg["reason"] << "\n";
      code = 2;
      break;
    }
  }
  zmq_close(sock);
  zmq_ctx_term(ctx);
  return code;
}
