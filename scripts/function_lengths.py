#!/usr/bin/python3
"""Functions longer than a bound in the C++ sources: each function body defined at namespace or class scope (its
signature may span lines), from the line of its opening brace's statement to its closing brace. Lambdas and
blocks inside a function count towards the function. Comments and string literals are stripped first.

Usage: function_lengths.py [--max N] [--check] [FILE...]   (default: src/**/*.{h,cpp} and apps/*.cpp, N = 80)
  prints every function over N lines (lines, file:line, name); with --check exits 1 if there is one.
"""
import argparse
import glob
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONTROL = re.compile(r"^\s*(if|for|while|switch|else|do|try|catch|return)\b")
SCOPE = re.compile(r"\b(namespace|struct|class|enum|union)\b[^()]*$|^\s*extern\s+\"C\"")


def stripped(text):
    # Comments, then string and character literals (kept as empty quotes, so braces inside them do not count).
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", lambda m: "\n" * m.group(0).count("\n"), text, flags=re.S)
    text = re.sub(r'R"(\w*)\((.*?)\)\1"', lambda m: '""' + "\n" * m.group(0).count("\n"), text, flags=re.S)
    text = re.sub(r'"(\\.|[^"\\\n])*"', '""', text)
    return re.sub(r"'(\\.|[^'\\\n])+'", "''", text)


def long_functions(path, limit):
    lines = stripped(open(path, encoding="utf-8").read()).split("\n")
    out = []
    scopes = []  # per open brace: "scope" (namespace, class) or "function" or "block"
    statement, start = "", 0
    fn_start, fn_name = None, ""
    for number, line in enumerate(lines, 1):
        for ch in line:
            if ch == "{":
                in_function = "function" in scopes
                head = statement.strip()
                if not in_function and SCOPE.search(head):
                    scopes.append("scope")
                elif not in_function and "(" in head and not CONTROL.match(head) and not head.endswith("=") \
                        and not re.search(r"=\s*\[[^\]]*\]\s*(\([^)]*\))?\s*(mutable)?\s*$", head):
                    scopes.append("function")
                    fn_start = start or number
                    fn_name = re.sub(r"\s+", " ", head.split("(")[0].split()[-1] if head.split("(")[0].split() else head)
                else:
                    scopes.append("block")
                statement, start = "", 0
            elif ch == "}":
                kind = scopes.pop() if scopes else "block"
                if kind == "function" and "function" not in scopes:
                    length = number - fn_start + 1
                    if length > limit:
                        out.append((length, path, fn_start, fn_name))
                statement, start = "", 0
            elif ch == ";":
                statement, start = "", 0
            else:
                if not statement.strip() and not ch.isspace():
                    start = number
                statement += ch
        statement += "\n"
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--max", type=int, default=80)
    parser.add_argument("--check", action="store_true")
    parser.add_argument("files", nargs="*")
    args = parser.parse_args()
    files = args.files or sorted(glob.glob(os.path.join(ROOT, "src", "**", "*.cpp"), recursive=True) +
                                 glob.glob(os.path.join(ROOT, "src", "**", "*.h"), recursive=True) +
                                 glob.glob(os.path.join(ROOT, "apps", "*.cpp")))
    found = [f for path in files for f in long_functions(path, args.max)]
    for length, path, line, name in sorted(found, reverse=True):
        print(f"{length} lines  {os.path.relpath(path, ROOT)}:{line}  {name}")
    if args.check and found:
        print(f"{len(found)} function(s) over {args.max} lines: split them", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
