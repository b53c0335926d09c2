"""The simulated world: field layout, route, pymunk physics, terrain, sensors, camera."""
