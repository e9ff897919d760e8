//! Fuzz target: the port-map parser and validator and the scenario-file parser (inline
//! maps included). Nothing may panic or abort, whatever the text.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(map) = portpilot_sim::map::from_toml_str(text) {
        // A map that loads answers its queries.
        let b = map.extent();
        let (x, y) = (0.5 * (b.min_x + b.max_x), 0.5 * (b.min_y + b.max_y));
        let _ = map.is_navigable(x, y);
        let _ = map.clearance(x, y, 200.0);
        let _ = map.raycast(x, y, 1.0, 0.0, 500.0, portpilot_sim::map::Layers::ALL);
    }
    let _ = portpilot_sim::scenario::from_toml_str(text);
});
