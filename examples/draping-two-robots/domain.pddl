; Collaborative draping of carbon-fibre plies (reference paper, Table I).
; The symbolic state is kept per ply, so two agents working on different plies never touch the
; same facts; that one agent does one thing at a time is the scheduler's job (its lanes).
(define (domain draping)
  (:requirements :strips :typing :negative-preconditions :equality)
  (:types
    ply - object
    location - object
    campose - object)
  (:constants
    home table mould - location
    cam-top cam-side - campose)
  (:predicates
    (ply-at ?p - ply ?l - location)        ; the ply lies at a location
    (carrier-at ?p - ply ?l - location)    ; whoever carries ?p (robot tool or hands) is at ?l
    (detected ?p - ply)                    ; the ply is localised on the table, grasp point known
    (gripped ?p - ply)                     ; the ply is held
    (draped ?p - ply)                      ; the ply is draped onto the mould
    (inspected ?p - ply)                   ; the draped ply was checked for defects
    (pictured ?p - ply)                    ; an image of the ply area was saved
    (annotated ?p - ply))                  ; notes on the ply were saved

  (:action move
    :parameters (?p - ply ?from ?to - location)
    :precondition (and (carrier-at ?p ?from) (not (= ?from ?to)))
    :effect (and (carrier-at ?p ?to) (not (carrier-at ?p ?from))))

  ; Move while holding the ply (Table I's Move, loaded): only possible while the ply is held.
  (:action carry
    :parameters (?p - ply ?from ?to - location)
    :precondition (and (carrier-at ?p ?from) (gripped ?p) (not (= ?from ?to)))
    :effect (and (carrier-at ?p ?to) (not (carrier-at ?p ?from))))

  ; Scan the table from camera pose ?c (the wrist camera moves there as part of the scan).
  (:action piece-detection
    :parameters (?p - ply ?c - campose)
    :precondition (ply-at ?p table)
    :effect (detected ?p))

  (:action gripper-activation
    :parameters (?p - ply)
    :precondition (and (detected ?p) (ply-at ?p table) (carrier-at ?p table) (not (gripped ?p)))
    :effect (and (gripped ?p) (not (ply-at ?p table))))

  (:action gripper-deactivation
    :parameters (?p - ply)
    :precondition (and (gripped ?p) (carrier-at ?p mould))
    :effect (and (ply-at ?p mould) (not (gripped ?p))))

  ; Recovery after a failed grasp: let go and forget the grasp point, so detection runs again.
  (:action gripper-reset
    :parameters (?p - ply)
    :precondition ()
    :effect (and (not (gripped ?p)) (not (detected ?p))))

  (:action draping
    :parameters (?p - ply)
    :precondition (and (ply-at ?p mould) (not (gripped ?p)))
    :effect (draped ?p))

  (:action visual-check
    :parameters (?p - ply)
    :precondition (draped ?p)
    :effect (inspected ?p))

  (:action capture-image
    :parameters (?p - ply)
    :precondition (draped ?p)
    :effect (pictured ?p))

  (:action record-note
    :parameters (?p - ply)
    :precondition (inspected ?p)
    :effect (annotated ?p)))
