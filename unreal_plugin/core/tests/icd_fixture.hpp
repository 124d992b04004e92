// A valid two-entity manifest as JSON text, and helpers to mutate it for rejection tests.
#pragma once

#include <string>

#include "mjt/json.hpp"

namespace fixture {

inline const char* kManifest = R"({
  "schema_version": "1.0", "scenario_id": "unit-0001", "tick": 7, "sim_time_s": 0.7,
  "world_bounds": {"x_min_m": -100.0, "y_min_m": -50.0, "x_max_m": 100.0, "y_max_m": 50.0,
                   "z_min_m": -10.0, "z_max_m": 200.0},
  "environment": {"time_of_day_h": 6.5, "visibility_m": 2500.0, "fog_density": 0.3,
                  "sun_azimuth_deg": 95.0, "sun_elevation_deg": 12.0, "threat_level": "HIGH"},
  "entities": [
    {"id": "v-0", "kind": "TRACKED_VEHICLE", "position_m": [10.0, -20.0, 3.5],
     "quat_wxyz": [0.92388, 0.0, 0.0, 0.382683], "velocity_mps": [1.0, 1.0, 0.0],
     "fuel_pct": 55.5, "ammo": 12, "status": "RESUPPLYING", "speed_mps": 1.414,
     "slope_deg": 4.0, "heading_deg": 45.0},
    {"id": "depot", "kind": "SUPPLY_DEPOT", "position_m": [-99, 49, 0]}
  ],
  "constraints": {"interdiction_rate": 0.4, "latency_ticks": 5, "fuel_leak_pct_per_tick": 0.0,
                  "speed_limit_factor": 1.0}
})";

inline mjt::json::Value manifest_value() { return mjt::json::parse(kManifest).value; }

/// Member `key` of object `v` (which must exist), for in-place edits.
inline mjt::json::Value& at(mjt::json::Value& v, const std::string& key) {
    for (auto& m : v.members()) {
        if (m.first == key) return m.second;
    }
    return v.set(key, mjt::json::Value::null());
}

inline void erase(mjt::json::Value& v, const std::string& key) {
    auto& ms = v.members();
    for (auto it = ms.begin(); it != ms.end(); ++it) {
        if (it->first == key) {
            ms.erase(it);
            return;
        }
    }
}

}  // namespace fixture
