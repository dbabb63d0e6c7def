/PROG  WRAPPED
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "long lines wrapped";
PROG_SIZE	= 812;
CREATE		= DATE 19-05-02  TIME 09:41:10;
MODIFIED	= DATE 19-05-02  TIME 09:44:36;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 7;
MEMORY_SIZE	= 1188;
PROTECT		= READ_WRITE;
TCD:  STACK_SIZE	= 0,
      TASK_PRIORITY	= 50,
      TIME_SLICE	= 0,
      BUSY_LAMP_OFF	= 0,
      ABORT_REQUEST	= 0,
      PAUSE_REQUEST	= 0;
DEFAULT_GROUP	= 1,*,*,*,*;
CONTROL_CODE	= 00000000 00000000;
/APPL
/MN
   1:  UFRAME_NUM=0 ;
   2:  UTOOL_NUM=1 ;
   3:J P[1:start of the jumping jack replay] 20% FINE    ;
   4:  IF (R[11:cycle count]<R[12:cycles wanted] AND DI[101:door closed]=ON AND
    :  DI[102:clamp ok]=ON),JMP LBL[10] ;
   5:  ! this comment was typed on the pendant and is long enough
    :  to wrap ;
   6:  LBL[10:replay] ;
   7:C P[2]
    :  P[3] 100mm/sec FINE    ;
   8:J P[4] 0.024sec CNT100    ;
/POS
P[1]{
   GP1:
	UF : 0, UT : 1,
	J1=    0.000 deg,	J2=    10.000 deg,	J3=    -20.000 deg,
	J4=    0.000 deg,	J5=    -70.000 deg,	J6=    0.000 deg
};
P[2]{
   GP1:
	UF : 0, UT : 1,		CONFIG : 'N U T, 0, 0, 0',
	X =  1200.000  mm,	Y =     0.000  mm,	Z =   800.000  mm,
	W =   180.000 deg,	P =     0.000 deg,	R =     0.000 deg
};
P[3]{
   GP1:
	UF : 0, UT : 1,		CONFIG : 'N U T, 0, 0, 0',
	X =  1200.000  mm,	Y =   100.000  mm,	Z =   900.000  mm,
	W =   180.000 deg,	P =     0.000 deg,	R =     0.000 deg
};
P[4]{
   GP1:
	UF : 0, UT : 1,
	J1=    0.100 deg,	J2=    10.000 deg,	J3=    -20.000 deg,
	J4=    0.000 deg,	J5=    -70.000 deg,	J6=    0.000 deg
};
/END
