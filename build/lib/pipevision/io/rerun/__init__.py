"""rerun: logging frames and detections (log, draw, entities, blueprint) and viewing recordings."""
