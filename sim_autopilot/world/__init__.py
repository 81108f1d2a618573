"""The simulated world: the scenario, the truth advanced at the physics rate (vehicle,
target, wind, navigation error), the beacon, the scoring, and the airframe that flies
the world's vehicle under the autopilot's demands."""
