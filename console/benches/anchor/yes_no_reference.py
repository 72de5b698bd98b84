"""The reference for the embedded planner's yes-or-no step decision
(docs/benchmarks.md, issue 41): the same GGUF through llama.cpp
(llama-cpp-python), the same prompts in SmolLM2's chat template, and the
log-probabilities of "yes" and "no" (and " yes", " no") as the reply's first
token. Per step action of each session named below: whether its reference
tree has the action, and the margin log P(yes) - log P(no); then, per
answer form, how many steps the model would take and the AUC of the margin
(needed over not needed: 0.5 is no signal).

Not part of `make test` (it compiles llama.cpp); once, outside the checkout:

    python3 -m venv /tmp/venv-llama
    /tmp/venv-llama/bin/pip install llama-cpp-python==0.3.36
    /tmp/venv-llama/bin/python console/benches/anchor/yes_no_reference.py \
        target/models/smollm2/SmolLM2-135M-Instruct.Q8_0.gguf [--system]

--system adds SmolLM2's default system prompt (its GGUF's chat template adds
it when a conversation has none; the console's template does not).
"""
import math
import os
import sys
import tomllib

import numpy as np
from llama_cpp import Llama

ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "..")
SYSTEM = "You are a helpful AI assistant named SmolLM, trained by Hugging Face"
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
WORDS = ["yes", "no", " yes", " no"]


def chat(user, system):
    head = f"<|im_start|>system\n{system}<|im_end|>\n" if system else ""
    return head + f"<|im_start|>user\n{user}<|im_end|>\n<|im_start|>assistant\n"


def auc(pos, neg):
    if not pos or not neg:
        return float("nan")
    return sum((p > n) + 0.5 * (p == n) for p in pos for n in neg) / (len(pos) * len(neg))


def main():
    gguf = sys.argv[1]
    system = SYSTEM if "--system" in sys.argv else None
    llm = Llama(model_path=gguf, n_ctx=1024, logits_all=True, verbose=False)
    ids = [llm.tokenize(w.encode(), add_bos=False, special=False)[0] for w in WORDS]

    def scores(user):
        toks = llm.tokenize(chat(user, system).encode(), add_bos=False, special=True)
        llm.reset()
        llm.eval(toks)
        logits = np.array(llm.scores[len(toks) - 1], dtype=np.float64)
        log_z = logits.max() + math.log(np.exp(logits - logits.max()).sum())
        return [logits[i] - log_z for i in ids]

    template = open(os.path.join(ROOT, "prompts/include_step.j2")).read().rstrip("\n")
    for q in ["Is Paris the capital of France? Answer yes or no.",
              "Is Berlin the capital of France? Answer yes or no."]:
        lp = scores(q)
        print(f"{q!r}: " + " ".join(f"{w!r} {v:.3f}" for w, v in zip(WORDS, lp)))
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
            prompt = (template.replace("{{ instruction }}", instruction)
                      .replace("{{ id }}", id_).replace("{{ description }}", description))
            lp = scores(prompt)
            rows.append((needed, lp))
            print(f"{task:9} {id_:26} needed={int(needed)} yes-no {lp[0] - lp[1]:+.3f}"
                  f"  ' yes'-' no' {lp[2] - lp[3]:+.3f}")
    for form, (y, n) in [("yes/no", (0, 1)), ("' yes'/' no'", (2, 3))]:
        margins = [(needed, lp[y] - lp[n]) for needed, lp in rows]
        taken = sum(m > 0 for _, m in margins)
        print(f"{form}: {taken} of {len(rows)} steps taken; AUC needed over not needed "
              f"{auc([m for k, m in margins if k], [m for k, m in margins if not k]):.3f} "
              f"({sum(k for k, _ in margins)} needed, {sum(not k for k, _ in margins)} not)")


main()
