#!/usr/bin/env python3
"""The longest functions of the Rust sources: lines from `fn` to its
closing brace, with the file's length. Usage:
    tools/fn_lengths.py [ROOT] [-n N] [--fn NAME]
ROOT defaults to the repository's src/. Braces inside strings, chars and
comments are skipped (raw strings too)."""
import os, re, sys

def strip(text):
    # Blank out comments, strings and char literals, keeping newlines.
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith('//', i):
            j = text.find('\n', i)
            j = n if j < 0 else j
            out.append(' ' * (j - i)); i = j
        elif text.startswith('/*', i):
            j = text.find('*/', i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r'[^\n]', ' ', text[i:j])); i = j
        elif c == 'r' and re.match(r'r#*"', text[i:i + 10]) and (i == 0 or not (text[i-1].isalnum() or text[i-1] == '_')):
            m = re.match(r'r(#*)"', text[i:])
            end = '"' + m.group(1)
            j = text.find(end, i + len(m.group(0)))
            j = n if j < 0 else j + len(end)
            out.append(re.sub(r'[^\n]', ' ', text[i:j])); i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == '\\' else 1
            out.append(re.sub(r'[^\n]', ' ', text[i:j + 1])); i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4]) or text.startswith("'\\u{", i):
            j = text.find("'", i + 1)
            out.append(' ' * (j + 1 - i)); i = j + 1
        else:
            out.append(c); i += 1
    return ''.join(out)

def functions(path):
    text = strip(open(path, encoding='utf-8').read())
    lines = text.split('\n')
    res = []
    for m in re.finditer(r'\bfn\s+([A-Za-z_][A-Za-z0-9_]*)', text):
        # The body's opening brace: the first '{' (or ';' for a declaration)
        # at parenthesis depth 0 after the name.
        i, depth = m.end(), 0
        while i < len(text):
            ch = text[i]
            if text.startswith('->', i): i += 2; continue
            if ch in '(<[': depth += 1
            elif ch in ')>]': depth -= 1
            elif ch == ';' and depth <= 0: i = -1; break
            elif ch == '{' and depth <= 0: break
            i += 1
        if i < 0 or i >= len(text):
            continue
        j, b = i, 0
        while j < len(text):
            if text[j] == '{': b += 1
            elif text[j] == '}':
                b -= 1
                if b == 0: break
            j += 1
        start = text.count('\n', 0, m.start()) + 1
        end = text.count('\n', 0, j) + 1
        res.append((end - start + 1, m.group(1), path, start, len(lines)))
    return res

def main():
    args = sys.argv[1:]
    n, only, root = 10, None, None
    while args:
        a = args.pop(0)
        if a == '-n': n = int(args.pop(0))
        elif a == '--fn': only = args.pop(0)
        else: root = a
    root = root or os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'src')
    fs = []
    for d, _, files in os.walk(root):
        for f in files:
            if f.endswith('.rs'):
                fs += functions(os.path.join(d, f))
    if only:
        fs = [f for f in fs if f[1] == only]
    fs.sort(reverse=True)
    rel = lambda p: os.path.relpath(p, os.path.join(root, '..'))
    print(f"{'lines':>5}  {'function':<28} {'file':<34} {'file lines':>10}")
    for length, name, path, start, flen in fs[:n]:
        print(f"{length:5}  {name:<28} {rel(path) + ':' + str(start):<34} {flen:10}")

main()
