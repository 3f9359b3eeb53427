"""The learner: a bootstrap over a curriculum, with three seams (docs/ARCHITECTURE.md).

Who decides a step (a Decider):
    deciders.py     Decider, Answer, ModelDecider (the model, asked as decide.py says)
    teacher.py      RulesTeacher (a rules folder decides: a test of the learner)
    lookahead.py    LookAhead (a search in copies of the training kitchen: a teacher)
How the model is asked:
    decide.py       the ways of asking (sections, option, score) and DecideConfig
    views.py        what the model reads of a situation, per prompt
    conversation.py the episode as one growing conversation (each decision its delta)
    ids.py          option templates and slot values, short ids
    selection.py    the paper's sectioned reply over the legal options
    prompts.py      the templates in prompts/ filled from the agent's knowledge
    caller.py       the one place that calls the model: ledger, exchange log, usage
Who writes a rule (a RuleWriter):
    writers.py      RuleWriter, InductionWriter, ModelWriter
    induce.py       rules built from decisions in code (chunking)
    decision_facts.py  a decision as an induced rule sees it: its things bound, what holds
    induced.py      an induced rule's record (induced.json), and what learning did
    rulegen.py      the model writes a rule (the paper's two steps), checked by replay
    shapes.py       options as the shapes of rule actions (what becomes a variable)
    edits.py        MemoryEdits: every change to procedural memory, with provenance
Ending, knowledge and checks:
    ending.py       each family's goal rule from the model, and its quit rules
    critic.py       the paper's critic: end conditions, keep / modify / remove
    oracle.py       world-knowledge questions (true / false / unknown)
    history.py      every decision given, which each new rule is checked against
    facts.py        an induced rule's candidate conditions, which it keeps, their English
The loop:
    config.py       LearnerConfig, resolved and checked once
    sources.py      LearningSource (decider + writer) and the run-time sources
    bootstrap.py    the checkpointed loop over a curriculum
    curriculum.py   curriculum files; filling a family's slots from a scene
    budgets.py      named budgets
    progress.py     progress lines and the time left
    log.py          the run log (events, steps, exchanges)
    practice.py     utilities learned by practice on a rules folder
    runner.py       one scored task with either agent (run and eval)
    decision_set.py the labelled decisions of the decision benchmark
"""
