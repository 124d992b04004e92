# Logistics state of one testbed vehicle at one tick (the ICD's EntityState, less the pose:
# the pose and velocity are on the vehicle's nav_msgs/Odometry topic).

uint8 NOMINAL=0
uint8 CRITICAL=1
uint8 RESUPPLYING=2
uint8 DISABLED=3

# stamp: simulation time of the tick; frame_id: the vehicle's base_link frame
std_msgs/Header header

# the testbed's entity id (e.g. vehicle-0); the ROS names use it with '-' as '_'
string entity_id

# fuel, percent of the tank, [0, 100]
float64 fuel_pct

# ground speed, m/s, >= 0 (NaN: not reported this tick)
float64 speed_mps

# terrain slope under the vehicle, degrees (NaN: not reported this tick)
float64 slope_deg

# ammunition, rounds
uint32 ammo

# operational status: one of the constants above
uint8 status
