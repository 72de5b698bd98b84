//! The language's behaviour, case by case as BT.CPP 4.10's `script_parser_test.cpp`
//! checks it (the expected values are BT.CPP's).

use super::*;
use std::collections::HashMap;

#[derive(Default)]
struct Map {
    entries: HashMap<String, Option<Value>>,
    enums: HashMap<String, i64>,
    bounds: Option<Bounds>,
}

impl Vars for Map {
    fn get(&self, n: usize, names: &[String]) -> Option<Option<&Value>> {
        self.entries.get(&names[n]).map(Option::as_ref)
    }
    fn create(&mut self, n: usize, names: &[String]) {
        self.entries.insert(names[n].clone(), None);
    }
    fn put(&mut self, n: usize, names: &[String], value: Value) -> Result<(), String> {
        self.entries.insert(names[n].clone(), Some(value));
        Ok(())
    }
    fn bounds(&self) -> Bounds {
        self.bounds.unwrap_or_default()
    }
    fn has_enums(&self) -> bool {
        !self.enums.is_empty()
    }
    fn enum_value(&self, name: &str) -> Option<i64> {
        self.enums.get(name).copied()
    }
}

fn run(vars: &mut Map, src: &str) -> Result<Value, String> {
    Script::parse(src).map_err(|e| e.message)?.run(vars)
}

fn real(vars: &mut Map, src: &str) -> f64 {
    run(vars, src)
        .unwrap_or_else(|e| panic!("{src}: {e}"))
        .to_real()
        .unwrap()
}

fn string(vars: &mut Map, src: &str) -> String {
    run(vars, src)
        .unwrap_or_else(|e| panic!("{src}: {e}"))
        .to_string()
}

#[test]
fn literals() {
    let v = &mut Map::default();
    assert_eq!(run(v, "628"), Ok(Value::Int(628)));
    assert_eq!(real(v, "-628"), -628.0);
    assert_eq!(run(v, "0x100"), Ok(Value::Int(256)));
    assert_eq!(run(v, "0X100"), Ok(Value::Int(256)));
    assert_eq!(real(v, "2.5"), 2.5);
    assert_eq!(real(v, "-2.5"), -2.5);
    assert_eq!(real(v, "3.14e2"), 314.0);
    assert_eq!(real(v, "3.14e-2"), 0.0314);
    assert_eq!(real(v, "3e2"), 300.0);
    assert_eq!(real(v, "3e-2"), 0.03);
    assert_eq!(string(v, "'hello world '"), "hello world ");
    assert_eq!(real(v, "true"), 1.0);
    assert_eq!(real(v, "false"), 0.0);
    assert!(Script::parse("65..66").is_ok(), "65 .. 66, not a real");
    assert!(run(v, "65..66").is_err(), "two numbers do not concatenate");
    assert_eq!(string(v, "A:='65'; B:='66'; A..B"), "6566");
}

#[test]
fn malformed_numbers_and_strings_do_not_parse() {
    for bad in [
        "0X100g", "0X100.", "3foo", "65.", "65.43foo", "'hello", "0x", "0xG", "3e", "3e+", "",
        "   ", "\t\n\r", "(1 + 2", "1 ? 2", "#",
    ] {
        assert!(Script::parse(bad).is_err(), "{bad:?} parsed");
    }
    let e = Script::parse("a := 3 +").unwrap_err();
    assert_eq!(e.offset, 8);
    assert!(
        e.message.starts_with("Expected operand at position 8"),
        "{}",
        e.message
    );
}

#[test]
fn numbers_beyond_their_type_do_not_parse() {
    let v = &mut Map::default();
    assert_eq!(run(v, "9223372036854775807"), Ok(Value::Int(i64::MAX)));
    assert_eq!(run(v, "0x7FFFFFFFFFFFFFFF"), Ok(Value::Int(i64::MAX)));
    for (src, at) in [
        ("n := 99999999999999999999", 5),
        ("n := 9223372036854775808", 5),
        ("0x8000000000000000", 0),
    ] {
        let e = Script::parse(src).unwrap_err();
        assert_eq!(e.offset, at, "{src}");
        assert!(
            e.message.starts_with("integer overflow: "),
            "{src}: {}",
            e.message
        );
    }
    // 4.10's from_chars: out of range when it overflows or underflows to zero; a
    // subnormal reads.
    assert_eq!(real(v, "1.5e308"), 1.5e308);
    assert_eq!(real(v, "1e-310"), 1e-310);
    assert_eq!(real(v, "0.0e999"), 0.0);
    for src in ["1e999", "x := 1.7976931348623159e308", "2e-324", "1.5e-999"] {
        let e = Script::parse(src).unwrap_err();
        let lit = src.trim_start_matches("x := ");
        assert_eq!(e.message, format!("Can't convert string [{lit}] to double"));
    }
}

#[test]
fn strings_are_refused_at_their_bound_before_they_are_built() {
    let v = &mut Map {
        bounds: Some(Bounds {
            value_bytes: 8,
            total_bytes: 40,
        }),
        ..Map::default()
    };
    run(v, "s := 'ab'; s = s .. s").unwrap();
    assert_eq!(run(v, "s = s .. s"), Ok(Value::Str("abababab".into())));
    assert_eq!(
        run(v, "s = s .. s"),
        Err("the string would be 16 bytes; a value holds at most 8 bytes".into())
    );
    assert_eq!(v.entries["s"], Some(Value::Str("abababab".into())), "kept");
    for src in ["s += 'x'", "s + 'x'", "s .. 1", "t := '123456789'"] {
        assert!(
            run(v, src).unwrap_err().contains("at most 8 bytes"),
            "{src}"
        );
    }
    // Every string read or built counts against the run's bound: here 5 × 8.
    assert!(run(v, "s; s; s; s; s").is_ok());
    assert_eq!(
        run(v, "s; s; s; s; s; 'a'"),
        Err(
            "the script would build or copy 41 bytes of strings in one run; the bound is 40 bytes"
                .into()
        )
    );
}

#[test]
fn depth_is_bounded() {
    let deep = format!("{}1{}", "(".repeat(100), ")".repeat(100));
    assert!(Script::parse(&deep)
        .unwrap_err()
        .message
        .contains("nests deeper"));
    let long = vec!["1"; 1000].join(" + ");
    assert!(Script::parse(&long)
        .unwrap_err()
        .message
        .contains("deeper than"));
    let ok = vec!["1"; 200].join(" + ");
    assert_eq!(real(&mut Map::default(), &ok), 200.0);
}

#[test]
fn variables_and_compound_assignment() {
    let v = &mut Map::default();
    assert!(run(v, "foo").is_err());
    assert_eq!(real(v, "x:= 3; y:=5; x+y"), 8.0);
    assert_eq!(v.entries.len(), 2);
    for (src, x) in [
        ("x+=1", 4.0),
        ("x += 1", 5.0),
        ("x-=1", 4.0),
        ("x -= 1", 3.0),
        ("x*=2", 6.0),
        ("x/=2", 3.0),
    ] {
        assert_eq!(real(v, src), x, "{src}");
        // x was created as an integer and stays one.
        assert_eq!(v.entries["x"], Some(Value::Int(x as i64)));
    }
    assert_eq!(real(v, "-x"), -3.0);
    assert_eq!(real(v, "y/2"), 2.5);
    assert_eq!(real(v, "y & x"), (5 & 3) as f64);
    assert_eq!(real(v, "y | x"), (5 | 3) as f64);
    assert_eq!(real(v, "y ^ x"), (5 ^ 3) as f64);
    assert!(run(v, "y ^ 5.1").is_err());
    assert!(run(v, "x/=2").is_err(), "1.5 does not fit the integer x");
    assert!(run(v, "new_var=69").is_err());
    assert!(!v.entries.contains_key("new_var"));
}

#[test]
fn strings_keep_their_type() {
    let v = &mut Map::default();
    assert_eq!(
        string(v, "A:='hello'; B:=' '; C:='world'; A+B+C"),
        "hello world"
    );
    assert_eq!(real(v, "x:=3; x"), 3.0);
    assert!(
        run(v, "x=A").is_err(),
        "'hello' does not convert to x's number"
    );
    assert!(run(v, "x='msg'").is_err());
    assert!(run(v, "A=1.0").is_err());
    assert!(run(v, " 'hello' = 'world' ").is_err());
    assert!(run(v, " 3.0 = 2.0 ").is_err());
    assert_eq!(string(v, "A .. ' ' .. B"), "hello  ");
    assert_eq!(string(v, "'v' .. -3"), "v-3.000000");
    assert!(run(v, "1 .. 2").is_err());
}

#[test]
fn comparisons_chain_and_convert() {
    let v = &mut Map::default();
    run(v, "x:=3; y:=5").unwrap();
    assert_eq!(real(v, "x < y"), 1.0);
    assert_eq!(real(v, "y != x"), 1.0);
    assert_eq!(real(v, "y == x"), 0.0);
    assert_eq!(real(v, " 'hello' < 'world'"), 1.0);
    assert_eq!(string(v, "y == x ? 'T' : 'F'"), "F");
    assert_eq!(real(v, " par1:='3'; par2:=3; par1==par2"), 1.0);
    assert_eq!(real(v, "1 < 2 < 3"), 1.0);
    assert_eq!(real(v, "1 < 2 > 3"), 0.0);
    assert_eq!(real(v, "5 == 5 != 3"), 1.0);
    assert_eq!(real(v, "0.1 + 0.2 == 0.3"), 1.0);
    assert_eq!(real(v, "A:=0; A!=-1"), 1.0);
    assert_eq!(real(v, "A:=-1; A!=-1"), 0.0);
    v.entries.insert("empty".into(), None);
    for src in ["empty < 0", "empty == 0", "empty + 1", "empty += 1"] {
        assert!(run(v, src).is_err(), "{src}");
    }
    v.enums.insert("RED".into(), 1);
    run(v, "c := 'RED'").unwrap();
    assert_eq!(real(v, "c == RED"), 1.0);
}

#[test]
fn precedence_is_btcpp_4_10s() {
    let v = &mut Map::default();
    for (src, want) in [
        ("5 - 2 + 1", 4.0),
        ("10 - 3 - 2", 5.0),
        ("12 / 3 / 2", 2.0),
        ("12 / 3 * 2", 8.0),
        ("2 + 3 * 4 - 1", 13.0),
        ("6 | 3 & 5", 7.0),
        ("true && (6 | 0)", 1.0),
        ("false || true && true", 1.0),
        ("false && true || true", 1.0),
        ("true || false && false", 1.0),
        ("(2 + 3) * 4", 20.0),
        ("!!true", 1.0),
        ("-(3 + 2)", -5.0),
        ("10 + -3", 7.0),
        ("true ? 2 + 3 : 10", 5.0),
        ("false ? 10 : 2 + 3", 5.0),
        ("~0", -1.0),
    ] {
        assert_eq!(real(v, src), want, "{src}");
    }
    assert_eq!(real(v, "a := b := 1"), 1.0, "the right side creates b");
    assert_eq!(real(v, "a := b = 2"), 2.0, "chained assignment");
    assert_eq!(v.entries["a"], Some(Value::Int(2)));
    assert_eq!(
        real(v, "a := 1 b := 2; a + b"),
        3.0,
        "statements need no ';'"
    );
}

#[test]
fn logic_evaluates_both_sides() {
    let v = &mut Map::default();
    run(v, "n := 0").unwrap();
    real(v, "false && (n += 1) > 0");
    assert_eq!(v.entries["n"], Some(Value::Int(1)));
    assert!(run(v, "2 && true").is_err(), "an integer 2 is not a bool");
}

#[test]
fn a_failed_create_leaves_an_empty_entry() {
    let v = &mut Map::default();
    assert!(run(v, "z := z + 1").is_err());
    assert_eq!(v.entries.get("z"), Some(&None));
}

proptest::proptest! {
    /// Any text parses or is refused, and what parses runs or fails, without a panic.
    #[test]
    fn any_text_parses_and_runs_without_a_panic(src in "[ a-z0-9_@'.:=+*/&|^~!<>?();\\-xé\\n]{0,40}") {
        if let Ok(s) = Script::parse(&src) {
            let mut v = Map::default();
            v.put(0, &["a".to_string()], Value::Int(3)).unwrap();
            let _ = s.run(&mut v);
            let _ = s.test(&mut v);
        }
    }
}
