//! `patrol_bad_world`: a valid component of the wrong world. It exports a calculator
//! (`example:calc/calc@0.1.0`), not `patrol:policy/agent`; a host must refuse it, saying the
//! agent export is missing.

wit_bindgen::generate!({
    inline: r#"
        package example:calc@0.1.0;

        interface calc {
            add: func(a: u32, b: u32) -> u32;
        }

        world calculator {
            export calc;
        }
    "#,
});

struct Calculator;

impl exports::example::calc::calc::Guest for Calculator {
    fn add(a: u32, b: u32) -> u32 {
        a.wrapping_add(b)
    }
}

export!(Calculator);
