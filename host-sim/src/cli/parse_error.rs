//! A command-line parse error as one line, like every other error of the program.
//!
//! clap renders an error over several lines (the message, tips, the usage, where to look);
//! this writes the message and the tips on one line from the error's kind and context, in
//! clap's words, so that nothing depends on the layout of clap's rendered text.

use clap::error::{ContextKind, ContextValue, ErrorKind};
use std::fmt::Write as _;

/// `e` as one line: `error: ` and clap's message with its tips, then where to look.
pub(super) fn one_line(e: &clap::Error) -> String {
    let mut text = String::from("error: ");
    if !message(e, &mut text) {
        match (e.kind().as_str(), std::error::Error::source(e)) {
            (Some(kind), _) => text.push_str(kind),
            (None, Some(source)) => {
                let _ = write!(text, "{source}");
            }
            (None, None) => text.push_str("unknown cause"),
        }
    }
    tips(e, &mut text);
    // A value parser's message may span lines; the error stays on one.
    let mut line = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    line.push_str(" (see --help)");
    line
}

/// Writes the message of `e`'s kind with its context; false if the context it needs is
/// missing (then the kind's own description stands for it).
fn message(e: &clap::Error, out: &mut String) -> bool {
    let string = |kind| match e.get(kind) {
        Some(ContextValue::String(s)) => Some(s.as_str()),
        _ => None,
    };
    let number = |kind| match e.get(kind) {
        Some(ContextValue::Number(n)) => Some(*n),
        _ => None,
    };
    let were = |n: isize| {
        if n > 1 {
            " were provided"
        } else {
            " was provided"
        }
    };
    let arg = string(ContextKind::InvalidArg);
    let value = string(ContextKind::InvalidValue);
    // Writing to a String cannot fail.
    let _ = match e.kind() {
        ErrorKind::ArgumentConflict => {
            let mut prior = e.get(ContextKind::PriorArg);
            if let Some(arg) = arg {
                if prior == Some(&ContextValue::String(arg.to_string())) {
                    prior = None;
                    let _ = write!(out, "the argument '{arg}' cannot be used multiple times");
                } else {
                    let _ = write!(out, "the argument '{arg}' cannot be used with");
                }
            } else if let Some(sub) = string(ContextKind::InvalidSubcommand) {
                let _ = write!(out, "the subcommand '{sub}' cannot be used with");
            } else {
                out.push_str(e.kind().as_str().unwrap_or_default());
            }
            match prior {
                Some(ContextValue::Strings(values)) => {
                    out.push(':');
                    for v in values {
                        let _ = write!(out, " {v}");
                    }
                }
                Some(ContextValue::String(v)) => {
                    let _ = write!(out, " '{v}'");
                }
                Some(_) => out.push_str(" one or more of the other specified arguments"),
                None => {}
            }
            Ok(())
        }
        ErrorKind::NoEquals => match arg {
            Some(arg) => write!(out, "equal sign is needed when assigning values to '{arg}'"),
            None => return false,
        },
        ErrorKind::InvalidValue => match (arg, value) {
            (Some(arg), Some("")) => {
                write!(out, "a value is required for '{arg}' but none was supplied")
            }
            (Some(arg), Some(value)) => write!(out, "invalid value '{value}' for '{arg}'"),
            _ => return false,
        }
        .map(|()| values_list(out, "possible values", e.get(ContextKind::ValidValue))),
        ErrorKind::InvalidSubcommand => match string(ContextKind::InvalidSubcommand) {
            Some(sub) => write!(out, "unrecognized subcommand '{sub}'"),
            None => return false,
        },
        ErrorKind::MissingRequiredArgument => match e.get(ContextKind::InvalidArg) {
            Some(ContextValue::Strings(args)) => {
                out.push_str("the following required arguments were not provided:");
                for a in args {
                    let _ = write!(out, " {a}");
                }
                Ok(())
            }
            _ => return false,
        },
        ErrorKind::MissingSubcommand => match string(ContextKind::InvalidSubcommand) {
            Some(sub) => write!(
                out,
                "'{sub}' requires a subcommand but one was not provided"
            )
            .map(|()| values_list(out, "subcommands", e.get(ContextKind::ValidSubcommand))),
            None => return false,
        },
        ErrorKind::TooManyValues => match (arg, value) {
            (Some(arg), Some(value)) => write!(
                out,
                "unexpected value '{value}' for '{arg}' found; no more were expected"
            ),
            _ => return false,
        },
        ErrorKind::TooFewValues => match (
            arg,
            number(ContextKind::ActualNumValues),
            number(ContextKind::MinValues),
        ) {
            (Some(arg), Some(actual), Some(min)) => write!(
                out,
                "{min} values required by '{arg}'; only {actual}{}",
                were(actual)
            ),
            _ => return false,
        },
        ErrorKind::ValueValidation => match (arg, value) {
            (Some(arg), Some(value)) => {
                let _ = write!(out, "invalid value '{value}' for '{arg}'");
                match std::error::Error::source(e) {
                    Some(source) => write!(out, ": {source}"),
                    None => Ok(()),
                }
            }
            _ => return false,
        },
        ErrorKind::WrongNumberOfValues => match (
            arg,
            number(ContextKind::ActualNumValues),
            number(ContextKind::ExpectedNumValues),
        ) {
            (Some(arg), Some(actual), Some(expected)) => write!(
                out,
                "{expected} values required for '{arg}' but {actual}{}",
                were(actual)
            ),
            _ => return false,
        },
        ErrorKind::UnknownArgument => match arg {
            Some(arg) => write!(out, "unexpected argument '{arg}' found"),
            None => return false,
        },
        _ => return false,
    };
    true
}

/// ` [NAME: a, b]` for the values of `list`, if there are any (a value that is empty or has
/// white space in quotes).
fn values_list(out: &mut String, name: &str, list: Option<&ContextValue>) {
    let Some(ContextValue::Strings(values)) = list else {
        return;
    };
    if values.is_empty() {
        return;
    }
    let shown: Vec<String> = values
        .iter()
        .map(|v| {
            if v.is_empty() || v.contains(char::is_whitespace) {
                format!("{v:?}")
            } else {
                v.clone()
            }
        })
        .collect();
    let _ = write!(out, " [{name}: {}]", shown.join(", "));
}

/// clap's suggestions: a similar subcommand, argument or value, and its other tips.
fn tips(e: &clap::Error, out: &mut String) {
    let similar = [
        (ContextKind::SuggestedSubcommand, "subcommand"),
        (ContextKind::SuggestedArg, "argument"),
        (ContextKind::SuggestedValue, "value"),
    ];
    for (kind, what) in similar {
        match e.get(kind) {
            Some(ContextValue::String(s)) => {
                let _ = write!(out, " tip: a similar {what} exists: '{s}'");
            }
            Some(ContextValue::Strings(names)) => {
                let names: Vec<String> = names.iter().map(|n| format!("'{n}'")).collect();
                let _ = if names.len() == 1 {
                    write!(out, " tip: a similar {what} exists: ")
                } else {
                    write!(out, " tip: some similar {what}s exist: ")
                };
                out.push_str(&names.join(", "));
            }
            Some(_) => out.push_str(" tip:"),
            None => {}
        }
    }
    if let Some(ContextValue::StyledStrs(tips)) = e.get(ContextKind::Suggested) {
        for tip in tips {
            let _ = write!(out, " tip: {tip}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::one_line;
    use clap::Parser;

    fn error_of(args: &[&str]) -> String {
        match super::super::Cli::try_parse_from(
            std::iter::once("host-sim").chain(args.iter().copied()),
        ) {
            Ok(_) => panic!("{args:?} parsed"),
            Err(e) => one_line(&e),
        }
    }

    /// Each kind of parse error the commands can meet, in clap's words on one line.
    #[test]
    fn parse_errors_are_one_line_in_clap_words() {
        let cases: &[(&[&str], &str)] = &[
            (
                &["trian"],
                "error: unrecognized subcommand 'trian' tip: a similar subcommand exists: \
                 'train' (see --help)",
            ),
            (
                &["train", "--teachr", "action"],
                "error: unexpected argument '--teachr' found tip: a similar argument exists: \
                 '--teacher' (see --help)",
            ),
            (
                &["world", "--frob"],
                "error: unexpected argument '--frob' found tip: to pass '--frob' as a value, \
                 use '-- --frob' (see --help)",
            ),
            (
                &["train", "--teacher"],
                "error: a value is required for '--teacher <TEACHER>' but none was supplied \
                 (see --help)",
            ),
            (
                &["train", "--horizon", "0"],
                "error: invalid value '0' for '--horizon <HORIZON>': 0 is not in 1..=65535 \
                 (see --help)",
            ),
            (
                &["bench", "--quick", "--quick"],
                "error: the argument '--quick' cannot be used multiple times (see --help)",
            ),
            (
                &["train", "--log", "a", "--replay", "b"],
                "error: the argument '--log <FILE>' cannot be used with '--replay <FILE>' \
                 (see --help)",
            ),
            (
                &["solve"],
                "error: the following required arguments were not provided: --weights \
                 <WEIGHTS> (see --help)",
            ),
            (
                &["bench", "--json=1"],
                "error: unexpected value '1' for '--json' found; no more were expected (see \
                 --help)",
            ),
        ];
        for (args, want) in cases {
            assert_eq!(error_of(args), *want, "{args:?}");
        }
    }
}
