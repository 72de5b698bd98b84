"""The step decision's signal through llama.cpp's llama-server (docs/benchmarks.md,
issue 41): yes_no_reference.py's 47 step questions (the same tasks, prompt and
AUC), asked of a running llama-server's `/completion`. Each answer word
(one token of the model's) is forced by a logit bias for one token, and the
server reports that token's log-probability before sampling (`n_probs`: the
softmax of the raw logits), so the margin is log P(yes) - log P(no) as the
model scores it.

Not part of `make test`. With `make llama-server` built, per model:

    target/llama-server -m MODEL.gguf --host 127.0.0.1 --port 8091 -c 1024 -np 1 &
    python3 console/benches/anchor/yes_no_server.py http://127.0.0.1:8091 FORM

FORM is how the question is put: `smollm` (SmolLM2's chat template without a
system prompt, as the console sends it; answers "yes" / "no"), `gemma`
(Gemma's turn markers; "yes" / "no"), or `plain` (the prompt's text alone, for
a base model; " yes" / " no" after its "Needed:").
"""
import json
import os
import sys
import tomllib
import urllib.request

ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "..")
TASKS = [
    ("smoothie", "examples/sessions/demo.toml", "Make a smoothie", "examples/trees/smoothie.xml"),
    ("cocktail", "examples/sessions/cocktail.toml", "Make a Margarita", "examples/trees/cocktail.xml"),
    ("tea", "examples/sessions/unseen/tea-kitchen.toml", "Make a cup of tea with two sugars",
     "examples/trees/unseen/tea.xml"),
    ("plants", "examples/sessions/unseen/plants.toml", "Water the plants", "examples/trees/unseen/plants.xml"),
    ("table", "examples/sessions/unseen/table.toml", "Set the table for dinner", "examples/trees/unseen/table.xml"),
    ("laundry", "examples/sessions/unseen/laundry.toml", "Do the laundry", "examples/trees/unseen/laundry.xml"),
    ("pancakes", "examples/sessions/unseen/pancakes.toml", "Make three pancakes",
     "examples/trees/unseen/pancakes.xml"),
]
FORMS = {
    "smollm": (lambda q: f"<|im_start|>user\n{q}<|im_end|>\n<|im_start|>assistant\n", ("yes", "no")),
    "gemma": (lambda q: f"<start_of_turn>user\n{q}<end_of_turn>\n<start_of_turn>model\n", ("yes", "no")),
    "plain": (lambda q: q, (" yes", " no")),
}


def auc(pos, neg):
    if not pos or not neg:
        return float("nan")
    return sum((p > n) + 0.5 * (p == n) for p in pos for n in neg) / (len(pos) * len(neg))


def post(url, path, body):
    req = urllib.request.Request(url + path, json.dumps(body).encode(),
                                 {"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=300) as r:
        return json.load(r)


def token_of(url, word):
    tokens = post(url, "/tokenize", {"content": word, "add_special": False})["tokens"]
    if len(tokens) != 1:
        sys.exit(f"{word!r} is {len(tokens)} tokens for this model, not one")
    return tokens[0]


def logprob(url, prompt, token):
    """The log-probability of `token` next, forced by a logit bias (a sampler:
    the reported probability is the raw logits' softmax)."""
    body = {"prompt": prompt, "n_predict": 1, "n_probs": 1, "temperature": 0,
            "logit_bias": [[token, 100.0]], "cache_prompt": True}
    first = post(url, "/completion", body)["completion_probabilities"][0]
    assert first["id"] == token, first
    return first["logprob"]


def main():
    url, form = sys.argv[1].rstrip("/"), sys.argv[2]
    wrap, words = FORMS[form]
    yes, no = (token_of(url, w) for w in words)
    template = open(os.path.join(ROOT, "prompts/include_step.j2")).read().rstrip("\n")
    for q in ["Is Paris the capital of France? Answer yes or no.",
              "Is Berlin the capital of France? Answer yes or no."]:
        print(f"{q!r}: {words[0]!r} {logprob(url, wrap(q), yes):.3f} "
              f"{words[1]!r} {logprob(url, wrap(q), no):.3f}")
    rows = []
    for task, config, instruction, reference in TASKS:
        with open(os.path.join(ROOT, config), "rb") as f:
            actions = tomllib.load(f)["vocabulary"]["actions"]
        tree = open(os.path.join(ROOT, reference)).read()
        for id_, a in actions.items():
            if id_ == "InformStaffProblem":
                continue
            description = a if isinstance(a, str) else a["description"]
            needed = f'"{id_}"' in tree or f"<{id_}" in tree
            prompt = wrap(template.replace("{{ instruction }}", instruction)
                          .replace("{{ id }}", id_).replace("{{ description }}", description))
            margin = logprob(url, prompt, yes) - logprob(url, prompt, no)
            rows.append((task, needed, margin))
            print(f"{task:9} {id_:26} needed={int(needed)} margin {margin:+.3f}", flush=True)
    margins = [m for _, _, m in rows]
    print(f"{form}: {sum(m > 0 for m in margins)} of {len(rows)} steps taken; margins "
          f"{min(margins):+.2f} to {max(margins):+.2f}; AUC needed over not "
          f"{auc([m for _, k, m in rows if k], [m for _, k, m in rows if not k]):.3f} "
          f"({sum(k for _, k, _ in rows)} needed, {sum(not k for _, k, _ in rows)} not)")
    for task in dict.fromkeys(t for t, _, _ in rows):
        pos = [m for t, k, m in rows if t == task and k]
        neg = [m for t, k, m in rows if t == task and not k]
        print(f"  {task:9} AUC {auc(pos, neg):.3f} ({len(pos)} needed, {len(neg)} not)")


main()
