pub fn version() -> &'static str { "x" }
