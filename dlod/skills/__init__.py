"""Skills: sensori-motor primitives, state recognition, task model and runner."""
