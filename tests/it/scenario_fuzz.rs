//! Random scenario files from the schema, valid and invalid: loading never panics, and every
//! error names the key it is about.

use std::path::Path;

use grasp_testbed::experiment::Scenario;
use proptest::prelude::*;
use toml::Value;

/// A value for a key: absent, one of its valid values, or one of its invalid ones.
fn choice(valid: Vec<Value>, invalid: Vec<Value>) -> impl Strategy<Value = Option<(Value, bool)>> {
    let v = valid.len();
    let i = invalid.len();
    (0..(v + i + v + i)).prop_map(move |k| {
        // Absent about half the time, so files mix a few settings.
        if k >= v + i {
            None
        } else if k < v {
            Some((valid[k].clone(), true))
        } else {
            Some((invalid[k - v].clone(), false))
        }
    })
}

fn f(x: f64) -> Value {
    Value::Float(x)
}

fn i(x: i64) -> Value {
    Value::Integer(x)
}

fn s(x: &str) -> Value {
    Value::String(x.into())
}

fn range(a: f64, b: f64) -> Value {
    Value::Array(vec![f(a), f(b)])
}

/// Every key of the schema with values that load and values that must not.
fn schema() -> Vec<(&'static str, Vec<Value>, Vec<Value>)> {
    vec![
        ("name", vec![s("fuzz")], vec![s(""), i(3)]),
        ("seed", vec![i(0), i(12345)], vec![s("x"), f(1.5)]),
        ("trials_per_object", vec![i(1), i(100)], vec![i(0), i(-1), i(1_000_000_000), s("ten")]),
        (
            "objects",
            vec![Value::Array(vec![s("box")]), Value::Array(vec![s("cup"), s("plate")])],
            vec![Value::Array(vec![s("teapot")]), Value::Array(vec![i(1)]), Value::Array(vec![s("box"), s("box")])],
        ),
        ("placement.x", vec![range(-0.1, 0.1)], vec![range(0.2, -0.2), range(-9.0, 9.0), s("wide")]),
        ("placement.y", vec![range(-0.1, 0.1)], vec![range(f64::NAN, 0.1)]),
        ("placement.yaw_deg", vec![range(-90.0, 90.0)], vec![range(-720.0, 0.0)]),
        ("placement.rest", vec![s("upright"), s("stable")], vec![s("sideways")]),
        ("placement.settle_s", vec![f(0.5)], vec![f(-1.0), f(100.0), f(f64::INFINITY)]),
        ("cameras.rig", vec![s("paper")], vec![s("circus")]),
        ("physics.timestep", vec![f(0.002)], vec![f(1.0), f(-0.001), f(0.0)]),
        ("physics.noslip_iterations", vec![i(0), i(4)], vec![i(1000), i(-1)]),
        ("physics.rapier_substeps", vec![i(1), i(4)], vec![i(0), i(17), i(-1)]),
        ("physics.friction", vec![range(0.5, 1.0)], vec![range(0.0, 0.5), range(1.0, 0.5), range(0.5, 50.0)]),
        ("physics.mass_scale", vec![range(1.0, 1.0)], vec![range(0.0, 1.0), range(2.0, 1.0)]),
        ("perception.method", vec![s("paper"), s("refined")], vec![s("magic")]),
        ("perception.cameras", vec![i(1), i(2)], vec![i(0), i(3)]),
        ("perception.views", vec![i(20), i(200)], vec![i(5), i(1_000_000), s("many")]),
        ("perception.noise", vec![s("perfect"), s("realistic")], vec![s("foggy")]),
        ("perception.noise_scale", vec![f(1.0)], vec![f(-1.0), f(50.0)]),
        ("perception.upright_prior", vec![Value::Boolean(true)], vec![s("yes")]),
        ("perception.rest_prior", vec![s("auto"), s("on"), s("off")], vec![s("maybe"), Value::Boolean(true)]),
        ("perception.calibration.rotation_deg", vec![f(0.5)], vec![f(-0.5), f(90.0)]),
        ("perception.calibration.focal_rel", vec![f(0.01)], vec![f(1.0)]),
        ("perception.colour", vec![], vec![s("red")]),
        ("grippiness", vec![], vec![f(0.3)]),
    ]
}

/// Puts `value` at a dotted `key` of `table`.
fn set(table: &mut toml::Table, key: &str, value: Value) {
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        t = t.entry(p.to_string()).or_insert_with(|| Value::Table(toml::Table::new())).as_table_mut().unwrap();
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
}

fn files() -> impl Strategy<Value = (String, Vec<(&'static str, bool)>)> {
    let parts: Vec<_> = schema().into_iter().map(|(k, v, bad)| choice(v, bad).prop_map(move |c| (k, c))).collect();
    parts.prop_map(|chosen| {
        let mut table = toml::Table::new();
        let mut used = Vec::new();
        for (key, c) in chosen {
            if let Some((value, ok)) = c {
                set(&mut table, key, value);
                used.push((key, ok));
            }
        }
        (toml::to_string(&table).expect("a table serialises"), used)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn loading_never_panics_and_errors_name_a_key((text, used) in files()) {
        let result = std::panic::catch_unwind(|| Scenario::parse(&text, Path::new("fuzz.toml")));
        prop_assert!(result.is_ok(), "panicked on:\n{text}");
        let all_valid = used.iter().all(|(_, ok)| *ok);
        let has = |k: &str| used.iter().any(|(key, _)| *key == k);
        match result.unwrap() {
            Ok(_) => prop_assert!(all_valid, "an invalid value loaded:\n{text}"),
            Err(e) => {
                let message = e.to_string();
                prop_assert!(!(all_valid && has("name") && has("objects")), "a valid file was refused: {message}\n{text}");
                prop_assert!(!e.key.is_empty(), "the error names no key: {message}\n{text}");
                let leaf = e.key.rsplit('.').next().unwrap_or(&e.key).split('[').next().unwrap_or("").to_string();
                prop_assert!(message.contains(&leaf), "{message}");
            }
        }
    }
}
