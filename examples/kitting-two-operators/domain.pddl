; A small kitting and assembly cell: parts are picked from bins into a kit tray, then a base
; plate is screwed and a cover is fitted. Different actions from the draping cell on purpose.
(define (domain kitting)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions)
  (:types
    part - object
    screw plate cover - part
    bin tray - object)
  (:constants tray1 - tray bin-plates bin-screws bin-covers - bin)
  (:predicates
    (in-bin ?p - part ?b - bin)
    (in-tray ?p - part ?t - tray)
    (mounted ?p - part)
    (fastened ?s - screw ?p - plate)
    (checked ?p - part))

  (:action pick-place
    :parameters (?p - part ?b - bin ?t - tray)
    :precondition (in-bin ?p ?b)
    :effect (and (in-tray ?p ?t) (not (in-bin ?p ?b))))

  (:action mount-plate
    :parameters (?p - plate ?t - tray)
    :precondition (in-tray ?p ?t)
    :effect (and (mounted ?p) (not (in-tray ?p ?t))))

  (:action fasten
    :parameters (?s - screw ?p - plate ?t - tray)
    :precondition (and (mounted ?p) (in-tray ?s ?t))
    :effect (and (fastened ?s ?p) (not (in-tray ?s ?t))))

  (:action fit-cover
    :parameters (?c - cover ?p - plate ?t - tray)
    :precondition (and (in-tray ?c ?t) (mounted ?p) (or (checked ?p) (not (mounted ?c))))
    :effect (and (mounted ?c) (not (in-tray ?c ?t))))

  (:action quality-check
    :parameters (?p - part)
    :precondition (mounted ?p)
    :effect (checked ?p)))
