# Logistics state of every testbed vehicle at one tick: one message for the whole fleet (what a
# logistics planner reads), on /fleet/status.

# stamp: simulation time of the tick; frame_id: map
std_msgs/Header header

# one entry per vehicle present at this tick, in the manifest's order
mjtestbed_msgs/VehicleStatus[] vehicles
